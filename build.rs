// `sqlx::migrate!` embeds `migrations/` at compile time: a new or edited migration must
// rebuild the crate even when no Rust file changed.
fn main() {
    println!("cargo:rerun-if-changed=migrations");
}
