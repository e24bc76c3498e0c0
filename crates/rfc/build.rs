//! With the `solver` feature, link the system OpenBLAS for clarabel's PSD cones: Debian's
//! `libopenblas-dev` is BLAS and LAPACK in one shared library, found on the linker's
//! default path (`OPENBLAS_LIB_DIR` adds a directory for a library installed elsewhere).
//! No `*-src` crate: openblas-src's build helper would bring an HTTP client and a TLS
//! stack into every clean build for a library that is already installed.

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-env-changed=OPENBLAS_LIB_DIR");
    if std::env::var_os("CARGO_FEATURE_SOLVER").is_none() {
        return;
    }
    if let Some(dir) = std::env::var_os("OPENBLAS_LIB_DIR") {
        println!("cargo:rustc-link-search=native={}", dir.to_string_lossy());
    }
    println!("cargo:rustc-link-lib=dylib=openblas");
}
