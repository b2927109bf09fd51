//! Compiles the firmware's C core (`cpe_wire.c`) for the host, with the warnings the firmware
//! build would treat as errors, so a host `cargo build` catches what the ARM build would.

fn main() {
    println!("cargo:rerun-if-changed=cpe_wire.c");
    println!("cargo:rerun-if-changed=cpe_wire.h");

    let mut build = cc::Build::new();
    build.file("cpe_wire.c").include(".");
    if build.get_compiler().is_like_msvc() {
        build.flag("/W4").flag("/WX");
    } else {
        build
            .flag("-std=c99")
            .flag("-pedantic")
            .flag("-Wall")
            .flag("-Wextra")
            .flag("-Werror");
    }
    build.compile("cpe_wire");
}
