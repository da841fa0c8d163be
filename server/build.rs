//! The page in `web/` is embedded at compile time; rebuild when any of its files changes, is added or removed.
fn main() {
    println!("cargo:rerun-if-changed=../web");
    println!("cargo:rerun-if-changed=../assets");
}
