//! Build script shared by every package: gives the binaries and test executables an rpath to
//! libtorch's `lib/`, so they run without LD_LIBRARY_PATH wherever the set-up script put it.
use std::path::PathBuf;

fn main() {
    println!("cargo:rerun-if-env-changed=LIBTORCH");
    let lib = match std::env::var_os("LIBTORCH") {
        Some(dir) => PathBuf::from(dir).join("lib"),
        None => return,
    };
    let lib = lib.canonicalize().unwrap_or(lib);
    println!("cargo:rustc-link-arg=-Wl,-rpath,{}", lib.display());
    // Nothing calls into libtorch_cuda directly (its kernels register themselves when it
    // loads), so the linker's --as-needed would drop it and CUDA would look absent.
    if lib.join("libtorch_cuda.so").is_file() {
        println!("cargo:rustc-link-arg=-Wl,--no-as-needed,-ltorch_cuda,--as-needed");
    }
}
