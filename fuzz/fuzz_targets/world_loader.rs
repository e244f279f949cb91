//! Fuzzes the world loader: any bytes must give a world or a clean error, never a panic.
//!
//! Run with `cargo +nightly fuzz run world_loader` from the repository root (needs
//! `cargo install cargo-fuzz`); the seed corpus is `tests/corpus/`.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        if let Ok(world) = gamenav::world::parse(text, std::path::Path::new("fuzz.ron")) {
            // A valid world must also describe itself and draw its instances cleanly.
            let _ = world.describe();
            let _ = world.warnings();
            let _ = world.instance(0);
        }
    }
});
