//! Property tests of the message decoders (layout 6): every field of a message from another
//! process is untrusted. Arbitrary counts, kinds, offsets, name lengths and values (NaN, inf,
//! any bit pattern) never panic or read past an array; a message is taken only when it fits
//! the model, and then bit-exactly. (Needs the `ipc` feature: `cargo test -p shared_types
//! --features ipc --test prop_messages`.)

use proptest::prelude::*;
use shared_types::messages::{
    join_frame, join_spatial_frame, robot_kind, split_sample, split_spatial_sample, Estimates,
    EstimatorInfo, MergeError, Name, SensorFrame, Truth, NAME_LEN, WIRE_BASE_COORDS, WIRE_BASE_DOF,
    WIRE_MAX_BODIES, WIRE_MAX_LINKS, WIRE_MAX_PARAMS, WIRE_PARAMS_PER_BODY,
};
use shared_types::spatial::{SpatialSample, SPATIAL_MAX_LINKS, SPATIAL_PARAMS_PER_BODY};
use shared_types::{Sample, MAX_LINKS, PARAMS_PER_BODY};

fn any_bits() -> impl Strategy<Value = f64> {
    prop_oneof![
        any::<u64>().prop_map(f64::from_bits),
        Just(f64::NAN),
        Just(f64::INFINITY),
        -1e3f64..1e3,
    ]
}

fn count() -> impl Strategy<Value = u32> {
    prop_oneof![0u32..12, any::<u32>(), Just(u32::MAX)]
}

fn kind() -> impl Strategy<Value = u32> {
    prop_oneof![
        Just(robot_kind::PLANAR),
        Just(robot_kind::SPATIAL),
        any::<u32>()
    ]
}

/// A frame with every field arbitrary (what corrupted shared memory looks like).
fn any_frame() -> impl Strategy<Value = SensorFrame> {
    (
        prop::array::uniform5((count(), kind())),
        prop::collection::vec(
            any_bits(),
            5 * WIRE_MAX_LINKS + 3 * WIRE_BASE_DOF + WIRE_BASE_COORDS,
        ),
        any::<u8>(),
    )
        .prop_map(|(heads, v, gripper)| {
            let mut f = SensorFrame::zeroed(0, 0);
            let mut it = v.into_iter();
            let mut fill = |a: &mut [f64]| a.iter_mut().for_each(|x| *x = it.next().unwrap());
            (f.resolver.n_links, f.resolver.robot) = heads[0];
            fill(&mut f.resolver.angle);
            (f.tachometer.n_links, f.tachometer.robot) = heads[1];
            fill(&mut f.tachometer.rate);
            (f.accelerometer.n_links, f.accelerometer.robot) = heads[2];
            fill(&mut f.accelerometer.joint);
            fill(&mut f.accelerometer.base);
            f.base_nav.robot = heads[3].1;
            fill(&mut f.base_nav.pose);
            fill(&mut f.base_nav.rate);
            (f.actuator.n_links, f.actuator.robot) = heads[4];
            f.actuator.gripper_closed = gripper;
            fill(&mut f.actuator.joint_torque);
            fill(&mut f.actuator.base_force);
            f
        })
}

fn same_bits(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

/// Whether every link-carrying message of `f` says `n` links of kind `robot`.
/// Makes every message of `f` say `n` links of kind `robot`, except message `spoil` (0..5; 5:
/// none), which keeps its arbitrary header.
fn made_to_fit(mut f: SensorFrame, n: usize, robot: u32, spoil: usize) -> SensorFrame {
    let l = n as u32;
    let heads = [
        (&mut f.resolver.n_links, &mut f.resolver.robot),
        (&mut f.tachometer.n_links, &mut f.tachometer.robot),
        (&mut f.accelerometer.n_links, &mut f.accelerometer.robot),
        (&mut f.actuator.n_links, &mut f.actuator.robot),
    ];
    for (k, (links, kind)) in heads.into_iter().enumerate() {
        if k != spoil {
            (*links, *kind) = (l, robot);
        }
    }
    if spoil != 4 {
        f.base_nav.robot = robot;
    }
    f
}

fn fits(f: &SensorFrame, n: usize, robot: u32) -> bool {
    let n = n as u32;
    [
        (f.resolver.n_links, f.resolver.robot),
        (f.tachometer.n_links, f.tachometer.robot),
        (f.accelerometer.n_links, f.accelerometer.robot),
        (n, f.base_nav.robot),
        (f.actuator.n_links, f.actuator.robot),
    ]
    .iter()
    .all(|&(l, k)| l == n && k == robot)
}

proptest! {
    /// An arbitrary frame joined as a spatial sample of n joints: taken iff every message
    /// says spatial and n joints, and then every value is the message's, bit for bit.
    #[test]
    fn arbitrary_frames_join_as_spatial_only_when_they_fit(
        f in any_frame(),
        n in 1usize..=SPATIAL_MAX_LINKS,
        t in any_bits(),
        spoil in 0usize..7,
    ) {
        // mostly frames that fit but for one message's arbitrary header (or none)
        let f = if spoil < 6 { made_to_fit(f, n, robot_kind::SPATIAL, spoil) } else { f };
        match join_spatial_frame(&f, t, n) {
            Ok(s) => {
                prop_assert!(fits(&f, n, robot_kind::SPATIAL));
                prop_assert!(same_bits(&s.q[..7], &f.base_nav.pose));
                prop_assert!(same_bits(&s.q[7..7 + n], &f.resolver.angle[..n]));
                prop_assert!(same_bits(&s.dq[..6], &f.base_nav.rate));
                prop_assert!(same_bits(&s.dq[6..6 + n], &f.tachometer.rate[..n]));
                prop_assert!(same_bits(&s.ddq[..6], &f.accelerometer.base));
                prop_assert!(same_bits(&s.ddq[6..6 + n], &f.accelerometer.joint[..n]));
                prop_assert!(same_bits(&s.tau[..6], &f.actuator.base_force));
                prop_assert!(same_bits(&s.tau[6..6 + n], &f.actuator.joint_torque[..n]));
                prop_assert_eq!(s.gripper, f.actuator.gripper_closed != 0);
                prop_assert_eq!(s.t.to_bits(), t.to_bits());
            }
            Err(e) => {
                prop_assert!(!fits(&f, n, robot_kind::SPATIAL));
                let text = e.to_string();
                prop_assert!(
                    matches!(e, MergeError::LinkCount { .. } | MergeError::Robot { .. }),
                    "{}", text
                );
            }
        }
    }

    /// The same for planar samples: a planar decoder never takes a spatial (or unknown) kind.
    #[test]
    fn arbitrary_frames_join_as_planar_only_when_they_fit(
        f in any_frame(),
        n in 1usize..=MAX_LINKS,
        spoil in 0usize..7,
    ) {
        let f = if spoil < 6 { made_to_fit(f, n, robot_kind::PLANAR, spoil) } else { f };
        match join_frame(&f, 0.5, n) {
            Ok(s) => {
                prop_assert!(fits(&f, n, robot_kind::PLANAR));
                prop_assert!(same_bits(&s.q[..3], &f.base_nav.pose[..3]));
                prop_assert!(same_bits(&s.q[3..3 + n], &f.resolver.angle[..n]));
                prop_assert!(same_bits(&s.tau[..3], &f.actuator.base_force[..3]));
            }
            Err(_) => prop_assert!(!fits(&f, n, robot_kind::PLANAR)),
        }
    }

    /// Every spatial sample crosses the sensor messages bit-exactly, and a planar sample too.
    #[test]
    fn samples_round_trip_bit_exactly(
        n in 1usize..=SPATIAL_MAX_LINKS,
        v in prop::collection::vec(any_bits(), 3 * 13 + 14),
        gripper in any::<bool>(),
    ) {
        let mut s = SpatialSample::zeroed(n);
        let mut it = v.iter().copied();
        for x in s.q[..7 + n].iter_mut() { *x = it.next().unwrap(); }
        for a in [&mut s.dq, &mut s.ddq, &mut s.tau] {
            for x in a[..6 + n].iter_mut() { *x = it.next().unwrap(); }
        }
        s.gripper = gripper;
        s.t = 0.25;
        let back = join_spatial_frame(&split_spatial_sample(&s), 0.25, n).unwrap();
        prop_assert!(same_bits(&back.q, &s.q) && same_bits(&back.dq, &s.dq));
        prop_assert!(same_bits(&back.ddq, &s.ddq) && same_bits(&back.tau, &s.tau));
        prop_assert_eq!(back.gripper, s.gripper);
        let mut p = Sample::zeroed(n);
        for (i, x) in p.q[..3 + n].iter_mut().enumerate() { *x = v[i]; }
        for (i, x) in p.tau[..3 + n].iter_mut().enumerate() { *x = v[20 + i]; }
        let back = join_frame(&split_sample(&p), 0.0, n).unwrap();
        prop_assert!(same_bits(&back.q, &p.q) && same_bits(&back.tau, &p.tau));
    }

    /// An info with arbitrary counts, kinds, offsets and names: names are at most 80 valid
    /// strings of at most NAME_LEN bytes, and a slot exists only for an offset of the info's
    /// robot kind.
    #[test]
    fn arbitrary_infos_decode_within_bounds(
        n_params in count(),
        robot in kind(),
        bodies in prop::collection::vec(any::<u8>(), WIRE_MAX_PARAMS),
        offsets in prop::collection::vec(prop_oneof![0u8..12, any::<u8>()], WIRE_MAX_PARAMS),
        name_len in count(),
        name_bytes in prop::collection::vec(any::<u8>(), NAME_LEN),
        i in prop_oneof![0usize..100, any::<usize>()],
    ) {
        let mut info = EstimatorInfo::empty();
        info.n_params = n_params;
        info.robot = robot;
        info.param_body.copy_from_slice(&bodies);
        info.param_kind.copy_from_slice(&offsets);
        for name in info.param_name.iter_mut() {
            *name = Name { len: name_len, bytes: name_bytes.clone().try_into().unwrap() };
        }
        let names: Vec<&str> = info.names().collect();
        prop_assert_eq!(names.len(), (n_params as usize).min(WIRE_MAX_PARAMS));
        prop_assert!(names.iter().all(|n| n.len() <= NAME_LEN));
        let per_body = match robot {
            robot_kind::PLANAR => Some(PARAMS_PER_BODY),
            robot_kind::SPATIAL => Some(SPATIAL_PARAMS_PER_BODY),
            _ => None,
        };
        let valid = i < names.len()
            && per_body.is_some_and(|pb| (offsets[i % WIRE_MAX_PARAMS] as usize) < pb);
        prop_assert_eq!(info.slot(i).is_some(), valid);
        prop_assert_eq!(info.param(i).is_some(), valid && robot == robot_kind::PLANAR);
        prop_assert_eq!(info.spatial_param(i).is_some(), valid && robot == robot_kind::SPATIAL);
        if let Some(p) = info.spatial_param(i) {
            prop_assert_eq!((p.body, p.param.offset()), info.slot(i).unwrap());
        }
    }

    /// Truth and estimates with arbitrary counts: lookups stay inside the arrays.
    #[test]
    fn arbitrary_truth_and_estimates_decode_within_bounds(
        n_bodies in count(),
        robot in kind(),
        body in prop_oneof![0usize..12, any::<usize>()],
        offset in prop_oneof![0usize..12, any::<usize>()],
        n_params in count(),
        words in prop::array::uniform2(any::<u64>()),
        i in prop_oneof![0usize..130, any::<usize>()],
    ) {
        let mut tr = Truth::zeroed(robot);
        tr.n_bodies = n_bodies;
        tr.value[WIRE_MAX_BODIES - 1][WIRE_PARAMS_PER_BODY - 1] = 1.0;
        let inside = body < (n_bodies as usize).min(WIRE_MAX_BODIES) && offset < WIRE_PARAMS_PER_BODY;
        prop_assert_eq!(tr.value_at(body, offset).is_some(), inside);
        let mut e = Estimates::zeroed();
        e.n_params = n_params;
        e.not_excited = words;
        prop_assert_eq!(e.values().len(), (n_params as usize).min(WIRE_MAX_PARAMS));
        prop_assert_eq!(e.sigmas().len(), e.values().len());
        let bit = i < 128 && (e.not_excited_mask() >> i) & 1 == 1;
        prop_assert_eq!(e.is_not_excited(i), bit);
    }
}
