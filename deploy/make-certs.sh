#!/usr/bin/env bash
# Make a test certificate authority and the certificates of a cpe deployment, with openssl.
#
#   deploy/make-certs.sh [OUT_DIR] [ROBOT_ID] [LAB_NAME...]
#
# OUT_DIR   where to write (default ./certs; created). Existing files are overwritten.
# ROBOT_ID  the robot id, e.g. r1 (default r1): the robot's certificate has CN=<ROBOT_ID>, which
#           is what the router's ACL (deploy/zenoh/robot-router.json5) knows it by.
# LAB_NAME  lab clients, each gets CN=lab-<LAB_NAME> (default: one, lab-pc).
#
# Writes, in OUT_DIR:
#   ca.pem, ca.key                  the test CA (keep ca.key off the robot and the lab PCs)
#   <ROBOT_ID>.pem, <ROBOT_ID>.key  the robot: server (router listener) and client (its services)
#   lab-<NAME>.pem, lab-<NAME>.key  each lab client
#   commander-<NAME>.pem, .key      each commander (the pusher, a teleop program): the only
#                                   identities the router lets put on cmd and estop; one per
#                                   name in COMMANDERS (default "pc")
#   stranger.pem, stranger.key      a client signed by another CA (stranger-ca.pem): the router
#                                   must refuse it (the tests use it)
#
# The robot's certificate names 127.0.0.1 and localhost only (the tests, or a lab PC reaching
# the robot through an SSH tunnel). To reach the robot by its address on the lab network, add
# its names: ROBOT_SANS="DNS:robot1.lab,IP:192.168.1.10" deploy/make-certs.sh ...
# Keys are ECDSA P-256; certificates are valid for CERT_DAYS days (default 825).
set -euo pipefail

command -v openssl >/dev/null || {
    echo "make-certs.sh: openssl not found (apt-get install openssl)" >&2
    exit 1
}

out=${1:-certs}
robot=${2:-r1}
shift $(($# > 2 ? 2 : $#))
labs=("$@")
[ ${#labs[@]} -gt 0 ] || labs=(pc)
days=${CERT_DAYS:-825}

case "$robot" in
    "" | *[!A-Za-z0-9_-]*)
        echo "make-certs.sh: robot id '$robot': use only letters, digits, '-' and '_'" >&2
        exit 2
        ;;
esac
for lab in "${labs[@]}"; do
    case "$lab" in
        "" | *[!A-Za-z0-9_-]*)
            echo "make-certs.sh: lab name '$lab': use only letters, digits, '-' and '_'" >&2
            exit 2
            ;;
    esac
done

mkdir -p "$out"
cd "$out"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

key() { openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$1" 2>/dev/null; chmod 600 "$1"; }

# ca NAME CN: a self-signed CA.
ca() {
    key "$1.key"
    openssl req -new -x509 -sha256 -days "$days" -key "$1.key" -out "$1.pem" -subj "/CN=$2" \
        -addext "basicConstraints=critical,CA:TRUE" \
        -addext "keyUsage=critical,keyCertSign,cRLSign" \
        -addext "subjectKeyIdentifier=hash"
}

# leaf NAME CN CA EXTENSIONS: a certificate for NAME, signed by CA.
leaf() {
    key "$1.key"
    openssl req -new -sha256 -key "$1.key" -out "$tmp/$1.csr" -subj "/CN=$2"
    printf '%s\n' "$4" >"$tmp/$1.ext"
    openssl x509 -req -sha256 -days "$days" -in "$tmp/$1.csr" -CA "$3.pem" -CAkey "$3.key" \
        -CAcreateserial -CAserial "$tmp/$3.srl" -out "$1.pem" -extfile "$tmp/$1.ext" 2>/dev/null
}

base="basicConstraints=critical,CA:FALSE
keyUsage=critical,digitalSignature,keyEncipherment
authorityKeyIdentifier=keyid"

ca ca "cpe test CA"
sans="DNS:localhost,IP:127.0.0.1${ROBOT_SANS:+,$ROBOT_SANS}"
leaf "$robot" "$robot" ca "$base
extendedKeyUsage=serverAuth,clientAuth
subjectAltName=$sans"
for lab in "${labs[@]}"; do
    leaf "lab-$lab" "lab-$lab" ca "$base
extendedKeyUsage=clientAuth"
done
read -r -a commanders <<<"${COMMANDERS:-pc}"
for c in "${commanders[@]}"; do
    case "$c" in
        "" | *[!A-Za-z0-9_-]*)
            echo "make-certs.sh: commander name '$c': use only letters, digits, '-' and '_'" >&2
            exit 2
            ;;
    esac
    leaf "commander-$c" "commander-$c" ca "$base
extendedKeyUsage=clientAuth"
done
ca stranger-ca "not the cpe CA"
leaf stranger stranger stranger-ca "$base
extendedKeyUsage=clientAuth"
rm -f stranger-ca.key

echo "certificates in $(pwd): ca.pem, $robot.pem (CN=$robot; $sans), $(printf 'lab-%s.pem ' "${labs[@]}")(clients), $(printf 'commander-%s.pem ' "${commanders[@]}")(commanders), stranger.pem (another CA)"
