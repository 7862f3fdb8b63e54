//! Fuzzes the BVH reader and everything a parsed file flows into: retargeting onto the
//! default character (through the CMU map and, for files on the character's own skeleton,
//! direct decoding), then export and re-import. None of it may panic or hang.
#![no_main]

use libfuzzer_sys::fuzz_target;
use recoil::motion::bvh::{Bvh, write_clip};
use recoil::motion::retarget::{RetargetOptions, import};
use std::sync::OnceLock;

fn character() -> &'static recoil::Character {
    static CHARACTER: OnceLock<recoil::Character> = OnceLock::new();
    CHARACTER.get_or_init(|| recoil::Library::embedded().expect("embedded library").character)
}

fuzz_target!(|data: &[u8]| {
    let Ok(bvh) = Bvh::parse(data, "fuzz.bvh") else { return };
    let character = character();
    if let Ok(clip) = import(&bvh, None, character, &RetargetOptions::default(), "fuzz") {
        let text = write_clip(&clip, character);
        let again = Bvh::parse(text.as_bytes(), "roundtrip.bvh").expect("exported BVH parses");
        import(&again, None, character, &RetargetOptions::default(), "fuzz").expect("exported BVH imports");
    }
});
