//! Refinement of skill parameters (section 6.1): constraints 1-3 and the per-primitive rules,
//! on hand-made primitives with known answers and on the recognised Interdigital Step.

mod ik_support;

use ik_support::{hand, N1, N2};
use regrasp_core::params::{PeakParams, SpanParams};
use regrasp_core::taxonomy::{Finger, GraspState, Primitive, Transition};
use regrasp_host::mapping::refine::{refine, End, Parameter, RefineConfig, Rule};
use regrasp_host::recognize::{recognize_frames, Options};
use regrasp_host::task::{HandParams, SkillParams, TaskModel, TaskPrimitive, WmParams};

fn peak(w: f64, px: f64, py: f64) -> WmParams {
    WmParams::Peak(PeakParams { w, px, py })
}
fn span(w: f64, ly: f64) -> WmParams {
    WmParams::Span(SpanParams { w, alpha: 0.7, ly })
}
fn st(s: &str) -> GraspState {
    s.parse().expect("state")
}
fn py(p: &WmParams) -> f64 {
    match p {
        WmParams::Peak(x) => x.py,
        WmParams::Span(x) => x.ly,
    }
}
fn px(p: &WmParams) -> f64 {
    match p {
        WmParams::Peak(x) => x.px,
        WmParams::Span(_) => f64::NAN,
    }
}

fn task(prims: Vec<(GraspState, GraspState, HandParams, HandParams)>) -> TaskModel {
    let initial_state = prims.first().map(|p| p.0).expect("one primitive");
    TaskModel {
        finger_segments: N1,
        pen_segments: N2,
        frames: 100,
        initial_state,
        primitives: prims
            .into_iter()
            .enumerate()
            .map(|(k, (from, to, initial, final_))| TaskPrimitive {
                transition: Transition::between(from, to).expect("transition"),
                start: 10 * k,
                end: 10 * k + 9,
                skill: SkillParams { initial, final_ },
            })
            .collect(),
    }
}

#[test]
fn constraint_3_moves_every_contact_into_the_robot_fingers_region() {
    let hand = hand("rs303-20dof"); // thumb [0.1, 0.7], index and middle [0.0, 0.7]
    let hp = HandParams {
        thumb: peak(0.3, 0.99, 0.0),
        index: peak(-0.3, -0.4, 0.1),
        middle: peak(-0.3, 0.5, -0.1),
    };
    let fin = HandParams {
        index: span(-0.05, 0.1),
        ..hp
    };
    let (out, report) = refine(
        &task(vec![(st("t+p i-p m-p"), st("t+p i-s m-p"), hp, fin)]),
        &hand,
        &RefineConfig::default(),
    );
    let p = &out.primitives[0].skill;
    assert_eq!(px(&p.initial.thumb), 0.7);
    assert_eq!(px(&p.initial.index), 0.0);
    assert_eq!(px(&p.initial.middle), 0.5);
    let c3: Vec<_> = report.by_rule(Rule::Constraint3).collect();
    assert!(c3.iter().any(|c| c.finger == Finger::Thumb
        && c.end == End::Initial
        && c.before == 0.99
        && c.after == 0.7));
    assert!(c3.iter().all(|c| c.parameter == Parameter::Px));
}

#[test]
fn constraint_1_brings_the_other_sides_contact_within_delta1_of_the_holder() {
    // Index (major, -) in span: the middle (-, P1) and thumb (+, P2) hold the pen. Eq. 12:
    // the thumb's py moves to the middle's +- delta1.
    let hand = hand("rs303-20dof");
    let hp = HandParams {
        thumb: peak(0.3, 0.5, 0.6),
        index: span(-0.05, 0.0),
        middle: peak(-0.3, 0.5, 0.1),
    };
    let next = HandParams {
        index: span(0.05, 0.0),
        ..hp
    };
    let cfg = RefineConfig {
        delta1: 0.15,
        ..RefineConfig::default()
    };
    let (out, report) = refine(
        &task(vec![(st("t+p i-s m-p"), st("t+p i+s m-p"), hp, next)]),
        &hand,
        &cfg,
    );
    let init = &out.primitives[0].skill.initial;
    assert!(
        (py(&init.thumb) - (0.1 + 0.15)).abs() < 1e-12,
        "thumb py {}",
        py(&init.thumb)
    );
    assert_eq!(py(&init.middle), 0.1);
    assert!(report
        .by_rule(Rule::Constraint1)
        .any(|c| c.finger == Finger::Thumb && c.end == End::Initial));
}

#[test]
fn constraint_2_puts_the_lone_contact_between_the_pair() {
    // All in contact, thumb the major (+) with the index (+, P1); middle (-) alone. Eq. 13:
    // the middle's py into [min(py0, py1) - delta2, max + delta3].
    let hand = hand("quad-16dof");
    let hp = HandParams {
        thumb: peak(0.3, 0.5, -0.2),
        index: peak(0.3, 0.5, 0.2),
        middle: peak(-0.3, 0.5, -0.9),
    };
    let fin = HandParams {
        thumb: span(0.05, -0.2),
        ..hp
    };
    let cfg = RefineConfig {
        delta2: 0.05,
        delta3: 0.05,
        ..RefineConfig::default()
    };
    let (out, report) = refine(
        &task(vec![(st("t+p i+p m-p"), st("t+s i+p m-p"), hp, fin)]),
        &hand,
        &cfg,
    );
    let init = &out.primitives[0].skill.initial;
    // Before the detaching rule copies the final posture's contacts over, constraint 2 moved
    // the middle to -0.25; the rule then sets it to the final posture's (constraint 1 there
    // puts it within delta1 = 0.1 of the index's 0.2: 0.1).
    assert!(report
        .by_rule(Rule::Constraint2)
        .any(|c| c.finger == Finger::Middle
            && c.end == End::Initial
            && (c.after + 0.25).abs() < 1e-12));
    assert!(
        (py(&init.middle) - 0.1).abs() < 1e-12,
        "middle py {}",
        py(&init.middle)
    );
}

#[test]
fn detaching_takes_the_final_minor_contacts_and_attaching_the_initial_ones() {
    let hand = hand("rs303-20dof");
    let wide = RefineConfig {
        delta1: 2.0,
        delta2: 2.0,
        delta3: 2.0,
    }; // constraints 1-2 idle
    let a = HandParams {
        thumb: peak(0.3, 0.5, 0.3),
        index: peak(-0.3, 0.5, 0.0),
        middle: peak(-0.3, 0.5, -0.3),
    };
    let b = HandParams {
        thumb: peak(0.3, 0.5, 0.35),
        index: span(-0.05, 0.0),
        middle: peak(-0.3, 0.5, -0.2),
    };
    let (out, _) = refine(
        &task(vec![(st("t+p i-p m-p"), st("t+p i-s m-p"), a, b)]),
        &hand,
        &wide,
    );
    let d = &out.primitives[0].skill;
    assert_eq!((py(&d.initial.thumb), py(&d.initial.middle)), (0.35, -0.2));
    assert_eq!((py(&d.final_.thumb), py(&d.final_.middle)), (0.35, -0.2));
    let (out, report) = refine(
        &task(vec![(st("t+p i-s m-p"), st("t+p i-p m-p"), b, a)]),
        &hand,
        &wide,
    );
    let at = &out.primitives[0].skill;
    assert_eq!((py(&at.final_.thumb), py(&at.final_.middle)), (0.35, -0.2));
    assert!(report
        .by_rule(Rule::MinorContacts)
        .all(|c| c.end == End::Final));
    assert_eq!(out.primitives[0].primitive(), Primitive::Attaching);
}

#[test]
fn refinement_hands_each_primitives_final_parameters_to_the_next() {
    let hand = hand("rs303-20dof");
    let a = HandParams {
        thumb: peak(0.3, 0.5, 0.3),
        index: peak(-0.3, 0.5, 0.0),
        middle: peak(-0.3, 0.5, -0.1),
    };
    let b = HandParams {
        index: span(-0.05, 0.0),
        ..a
    };
    let b2 = HandParams {
        thumb: peak(0.3, 0.6, 0.5),
        ..b
    }; // recognised slightly differently
    let c = HandParams {
        index: span(0.05, 0.2),
        ..b2
    };
    let (out, report) = refine(
        &task(vec![
            (st("t+p i-p m-p"), st("t+p i-s m-p"), a, b),
            (st("t+p i-s m-p"), st("t+p i+s m-p"), b2, c),
        ]),
        &hand,
        &RefineConfig::default(),
    );
    assert_eq!(
        out.primitives[1].skill.initial,
        out.primitives[0].skill.final_
    );
    assert!(report
        .by_rule(Rule::Continuity)
        .any(|ch| ch.primitive == 1 && ch.finger == Finger::Thumb));
}

#[test]
fn refined_interdigital_step_holds_minor_contacts_through_every_primitive() {
    // Figure 18's observation, as a property of the refined recognised demonstration: within a
    // primitive the minor fingers' pen contacts do not change, and each primitive starts from
    // the previous one's refined final posture.
    let demo = regrasp_host::synth::demo().expect("demo");
    let rec = recognize_frames(demo.frames(), &Options::default()).expect("recognition");
    for name in ik_support::HANDS {
        let hand = hand(name);
        let (out, report) = refine(&rec.task, &hand, &RefineConfig::default());
        println!(
            "{name}: {} changes ({} C1, {} C2, {} C3, {} minor, {} continuity), {} skipped",
            report.changes.len(),
            report.by_rule(Rule::Constraint1).count(),
            report.by_rule(Rule::Constraint2).count(),
            report.by_rule(Rule::Constraint3).count(),
            report.by_rule(Rule::MinorContacts).count(),
            report.by_rule(Rule::Continuity).count(),
            report.skipped.len()
        );
        for p in &out.primitives {
            for f in Finger::ALL.into_iter().filter(|f| *f != p.finger()) {
                assert_eq!(
                    py(p.skill.initial.get(f)),
                    py(p.skill.final_.get(f)),
                    "{name} {:?} {f:?}",
                    p.primitive()
                );
            }
            for f in Finger::ALL {
                if let WmParams::Peak(q) = p.skill.initial.get(f) {
                    let (lo, hi) = hand.finger(f).contact;
                    assert!(q.px >= lo && q.px <= hi);
                }
            }
        }
        // Consecutive primitives in the same state: the next starts from the previous one's
        // refined final posture; only a detaching then re-sets its minor contacts to its own
        // final ones (its rule), so there the major finger's parameters are what carry over.
        for w in out.primitives.windows(2) {
            if w[0].final_state() == w[1].initial_state() {
                if w[1].primitive() == Primitive::Detaching {
                    let m = w[1].finger();
                    assert_eq!(w[0].skill.final_.get(m), w[1].skill.initial.get(m));
                } else {
                    assert_eq!(w[0].skill.final_, w[1].skill.initial);
                }
            }
        }
        assert_eq!(out.primitives.len(), rec.task.primitives.len());
    }
}
