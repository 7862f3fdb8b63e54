//! Fuzzes the BVH reader and everything a parsed file flows into: import onto the default
//! character (CMU map, or direct decoding of files on the character's own skeleton), a
//! retarget through a map made from the file's own joints (so axis, unit and rest-correction
//! inference run on arbitrary skeletons — rests that are no standing pose take their axes from
//! the motion), its self-check and glTF export, then BVH export and re-import. None of it may
//! panic.
#![no_main]

use libfuzzer_sys::fuzz_target;
use recoil::motion::bvh::{Bvh, write_clip};
use recoil::motion::gltf::clips_gltf;
use recoil::motion::retarget::{
    JointMap, RetargetOptions, check_retarget, import, retarget, source_axes,
};
use std::sync::OnceLock;

fn character() -> &'static recoil::Character {
    static CHARACTER: OnceLock<recoil::Character> = OnceLock::new();
    CHARACTER.get_or_init(|| recoil::Library::embedded().expect("embedded library").character)
}

fuzz_target!(|data: &[u8]| {
    let Ok(bvh) = Bvh::parse(data, "fuzz.bvh") else { return };
    let character = character();
    let options = RetargetOptions::default();
    if let Ok(clip) = import(&bvh, None, character, &options, "fuzz") {
        let text = write_clip(&clip, character);
        let again = Bvh::parse(text.as_bytes(), "roundtrip.bvh").expect("exported BVH parses");
        import(&again, None, character, &options, "fuzz").expect("exported BVH imports");
    }
    // Character joints mapped onto the file's joints in order.
    let joints = recoil::character::joint_names()
        .iter()
        .zip(bvh.joint_names())
        .map(|(c, s)| (c.to_string(), s.to_string()))
        .collect();
    let map = JointMap { joints, ..JointMap::default() };
    if let Ok(clip) = retarget(&bvh, &map, character, &options, "fuzz") {
        assert!(clip.poses().iter().all(|p| p.is_finite()), "retarget produced non-finite poses");
        let axes = source_axes(&bvh, &map, None).expect("axes of a file that retargets");
        assert!(!axes.up.is_empty() && !axes.forward.is_empty());
        let _ = check_retarget(&bvh, &map, character, &options, &clip);
        let gltf = clips_gltf(character, &[&clip]).expect("a retargeted clip exports as glTF");
        gltf.to_glb().expect("and as a .glb");
    }
});
