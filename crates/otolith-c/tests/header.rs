//! `include/otolith.h` is what cbindgen generates from the source now: a stale header fails
//! here. Regenerate with `OTOLITH_BLESS=1 cargo test -p otolith-c --test header`.

#[test]
fn the_committed_header_is_current() {
    let crate_dir = env!("CARGO_MANIFEST_DIR");
    let config = cbindgen::Config::from_file(format!("{crate_dir}/cbindgen.toml")).expect("cbindgen.toml");
    let mut generated = Vec::new();
    cbindgen::Builder::new()
        .with_config(config)
        .with_src(format!("{crate_dir}/src/lib.rs"))
        .generate()
        .expect("cbindgen generates the header")
        .write(&mut generated);
    let path = format!("{crate_dir}/include/otolith.h");
    if std::env::var_os("OTOLITH_BLESS").is_some() {
        std::fs::write(&path, &generated).expect("write the header");
    }
    let committed = std::fs::read(&path).unwrap_or_default();
    assert!(
        committed == generated,
        "{path} is stale: regenerate it with OTOLITH_BLESS=1 cargo test -p otolith-c --test header"
    );
}
