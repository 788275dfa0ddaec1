//! The round trip (issue 5) on every generated sequence and both shipped hands, through the
//! same path as `regrasp plan`: recognition, refinement, mapping, the robot's trajectory
//! recognised again. `generate`'s defaults make the demonstrations (as a user gets them).
//!
//! Two of the six combinations hold (both on the default rs303 hand). The four that do not
//! are kept as ignored tests naming why, so that `cargo test -- --ignored` shows where the
//! mapping stands (issue 5).

use regrasp_host::commands::plan::plan_recognition;
use regrasp_host::hand::{hands_dir, HandModel};
use regrasp_host::mapping::roundtrip::Verdict;
use regrasp_host::recognize::{recognize_frames, Options};
use regrasp_host::synth::{Demonstration, Sequence, SynthConfig};

fn verdict(sequence: Sequence, hand: &str) -> (Verdict, usize) {
    let hand = HandModel::load(hands_dir().join(hand)).expect("shipped hand loads");
    let demo = Demonstration::new(sequence, SynthConfig::default()).expect("demonstration");
    let options = Options::default();
    let rec = recognize_frames(demo.frames(), &options).expect("recognition");
    let planned = plan_recognition(rec, &hand, &options).expect("mapping");
    let rt = planned.round_trip;
    (rt.verdict, rt.expected.len())
}

fn assert_same(sequence: Sequence, hand: &str) {
    let (v, n) = verdict(sequence, hand);
    assert_eq!(v, Verdict::Same, "{sequence:?} on {hand} ({n} primitives)");
}

#[test]
fn robot_repeats_the_interdigital_step_on_the_rs303_hand() {
    assert_same(Sequence::InterdigitalStep, "rs303-20dof");
}

#[test]
fn robot_repeats_lift_and_return_on_the_rs303_hand() {
    assert_same(Sequence::LiftAndReturn, "rs303-20dof");
}

#[test]
#[ignore = "open (issue 5): with the goals the quad trajectory cuts the clearance guard's corner between waypoints; with the paper's objective the index leaves the pen while the middle detaches"]
fn robot_repeats_lift_and_return_on_the_quad_hand() {
    assert_same(Sequence::LiftAndReturn, "quad-16dof");
}

#[test]
#[ignore = "open (issue 5): with the pen fixed in the hand frame after the first posture, the quad index finds no contact posture on the pen's other side after its crossover"]
fn robot_repeats_span_ends_on_the_quad_hand() {
    assert_same(Sequence::SpanEnds, "quad-16dof");
}

#[test]
#[ignore = "open (issue 5): with the pen fixed in the hand frame after the first posture, the rs303 index finds no contact posture on the pen's other side after its crossover"]
fn robot_repeats_span_ends_on_the_rs303_hand() {
    assert_same(Sequence::SpanEnds, "rs303-20dof");
}

#[test]
#[ignore = "open (issue 5): the quad thumb's detaching is read as the index's (the index's straight approach to its contact posture touches, leaves and touches the pen again)"]
fn robot_repeats_the_interdigital_step_on_the_quad_hand() {
    assert_same(Sequence::InterdigitalStep, "quad-16dof");
}
