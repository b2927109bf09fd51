//! Compiles the firmware's C core (`cpe_wire.c`, `cpe_cmd.c`, `cpe_drive.c`) for the host, with
//! the warnings the firmware build would treat as errors, so a host `cargo build` catches what
//! the ARM build would.

const CORE: [&str; 3] = ["cpe_wire", "cpe_cmd", "cpe_drive"];

fn main() {
    let mut build = cc::Build::new();
    for name in CORE {
        println!("cargo:rerun-if-changed={name}.c");
        println!("cargo:rerun-if-changed={name}.h");
        build.file(format!("{name}.c"));
    }
    build.include(".");
    if build.get_compiler().is_like_msvc() {
        build.flag("/W4").flag("/WX");
    } else {
        build
            .flag("-std=c99")
            .flag("-pedantic")
            .flag("-Wall")
            .flag("-Wextra")
            .flag("-Wconversion")
            .flag("-Wsign-conversion")
            .flag("-Werror");
    }
    build.compile("cpe_core");
}
