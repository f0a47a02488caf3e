//! The URDF loader on arbitrary bytes: never a panic, an abort or a hang. Bytes that are not
//! UTF-8 go through the same check as a file (`model::input::text_of`).
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = flexarm::model::input::text_of(data.to_vec()) {
        if let Err(e) = flexarm::model::urdf::load_str(&text, "fuzz.urdf") {
            assert!(e.to_string().len() < 4096, "message too long");
        }
    }
});
