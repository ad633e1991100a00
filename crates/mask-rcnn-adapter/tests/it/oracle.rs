//! The oracle: its masks are the observation's ground-truth instances, and ALFRED's rule maps
//! them back to the objects.

use hacr_mask_rcnn_adapter::{AnyMasker, MaskerError, OracleMasker, TargetMasker};
use hacr_sim::{render, render_instances, Grid, SimEnvironment, SimEpisode, World};
use hacr_types::{
    Action, Environment, InteractionTarget, LowAction, ObjectClass, ObjectMasker, Observation,
    Pose, RgbFrame, FRAME_SIZE,
};

fn world_with_two_apples() -> World {
    let pose = Pose {
        gx: 0,
        gz: 0,
        rotation: 0,
        horizon: 30,
    };
    let mut world = World::new(Grid::open(-4, -4, 9, 9), pose, 0.9);
    let class = |n: &str| ObjectClass::from_name(n).unwrap();
    let table = world.add_object(
        "SideTable|+00.00|+00.40|+00.75",
        class("SideTable"),
        [0.0, 0.4, 0.75],
        [0.3, 0.4, 0.2],
    );
    for (id, x) in [
        ("Apple|-00.15|+00.85|+00.75", -0.15),
        ("Apple|+00.15|+00.85|+00.75", 0.15),
    ] {
        let h = world.add_object(id, class("Apple"), [x, 0.85, 0.75], [0.05, 0.05, 0.05]);
        world.place(h, table);
    }
    world
}

/// What an environment asked for instances shows of `world`.
fn observe(world: &World) -> Observation {
    let f = render(world, world.agent.pose, FRAME_SIZE, &world.palette());
    Observation {
        rgb: f.rgb_frame(),
        failure: None,
        instances: Some(f.instance_frame(world)),
    }
}

#[test]
fn the_oracle_returns_each_visible_instance_and_its_mask_picks_that_object() {
    let mut world = world_with_two_apples();
    let mut oracle = OracleMasker::new();
    let apple = ObjectClass::from_name("Apple").unwrap();
    let frame = observe(&world);
    // Without the ground-truth instances it cannot answer, and says why.
    let bare = Observation {
        instances: None,
        ..frame.clone()
    };
    assert!(matches!(
        oracle.instances(&bare, apple).unwrap_err(),
        MaskerError::NoInstances
    ));
    let found = oracle.instances(&frame, apple).unwrap();
    assert_eq!(found.len(), 2);
    let truth = render_instances(&world, world.agent.pose, FRAME_SIZE);
    for m in &found {
        assert_eq!(m.score, 1.0);
        // Every pixel of the mask shows one and the same apple.
        let ids: std::collections::BTreeSet<u32> = (0..FRAME_SIZE * FRAME_SIZE)
            .filter(|&i| m.mask.pixels()[i] != 0)
            .map(|i| truth.instance[i])
            .collect();
        assert_eq!(ids.len(), 1);
    }
    assert!(found[0].mask.area() >= found[1].mask.area());
    let table = ObjectClass::from_name("SideTable").unwrap();
    assert_eq!(oracle.instances(&frame, table).unwrap().len(), 1);
    assert!(oracle
        .instances(&frame, ObjectClass::from_name("Mug").unwrap())
        .unwrap()
        .is_empty());
    // The mask, given to the simulator, picks up that apple.
    let action = Action {
        kind: LowAction::Pickup,
        target: Some(InteractionTarget::Mask(found[0].mask.clone())),
    };
    world.step(&action).unwrap();
    assert!(world.agent.held.is_some());
}

#[test]
fn the_oracle_refuses_a_frame_of_another_size() {
    let world = world_with_two_apples();
    let mut oracle = OracleMasker::new();
    let small = Observation {
        rgb: RgbFrame {
            size: 64,
            pixels: vec![[0; 3]; 64 * 64],
        },
        ..observe(&world)
    };
    let err = oracle
        .instances(&small, ObjectClass::from_name("Apple").unwrap())
        .unwrap_err();
    assert!(matches!(
        err,
        MaskerError::FrameSize {
            expected: 64,
            got: 300
        }
    ));
    assert_eq!(
        err.to_string(),
        "frame is 300x300 pixels, the masker works on 64x64"
    );
}

#[test]
fn the_oracle_still_names_every_object_after_one_before_it_is_sliced() {
    let mut world = world_with_two_apples();
    let class = |n: &str| ObjectClass::from_name(n).unwrap();
    let knife = world.add_object(
        "Knife|+00.05|+00.82|+00.75",
        class("Knife"),
        [0.05, 0.82, 0.75],
        [0.08, 0.01, 0.01],
    );
    let table = world.find("SideTable|+00.00|+00.40|+00.75").unwrap();
    world.place(knife, table);
    let by_id = |id: &str| Action {
        kind: LowAction::Pickup,
        target: Some(InteractionTarget::ObjectId(id.to_string())),
    };
    world.step(&by_id("Knife|+00.05|+00.82|+00.75")).unwrap();
    // Slicing the first apple leaves it in the object list, gone, with the slices after the
    // rest: the second apple keeps its handle.
    let first = "Apple|-00.15|+00.85|+00.75";
    world
        .step(&Action {
            kind: LowAction::Slice,
            target: Some(InteractionTarget::ObjectId(first.to_string())),
        })
        .unwrap();
    assert!(world.find(first).is_none());
    let mut oracle = OracleMasker::new();
    let frame = observe(&world);
    let apples = oracle.instances(&frame, class("Apple")).unwrap();
    assert_eq!(apples.len(), 1, "the apple not sliced");
    let truth = render_instances(&world, world.agent.pose, FRAME_SIZE);
    let second = world.find("Apple|+00.15|+00.85|+00.75").unwrap();
    assert_eq!(
        hacr_sim::resolve_mask(&world, &apples[0].mask, &truth),
        Some(second)
    );
    assert!(!oracle
        .instances(&frame, class("AppleSliced"))
        .unwrap()
        .is_empty());
}

#[test]
fn the_oracle_answers_from_an_environment_that_adds_instances() {
    let world = world_with_two_apples();
    let episode = SimEpisode {
        task_id: String::new(),
        world: world.clone(),
        task: None,
        annotations: Vec::new(),
        expert: None,
    };
    let apple = ObjectClass::from_name("Apple").unwrap();
    let mut env = SimEnvironment::new(FRAME_SIZE).with_instances();
    let first = env.reset(&episode).unwrap();
    let found = OracleMasker::new().instances(&first, apple).unwrap();
    assert_eq!(
        found,
        OracleMasker::new()
            .instances(&observe(&world), apple)
            .unwrap()
    );
    assert_eq!(found.len(), 2);
    // An environment not asked for them gives the oracle nothing to read.
    let first = SimEnvironment::new(FRAME_SIZE).reset(&episode).unwrap();
    assert!(OracleMasker::new().instances(&first, apple).is_err());
}

#[test]
fn the_target_masker_gives_the_subgoals_own_instance_of_a_class_and_the_oracles_otherwise() {
    let world = world_with_two_apples();
    let frame = observe(&world);
    let apple = ObjectClass::from_name("Apple").unwrap();
    let all = OracleMasker::new().instances(&frame, apple).unwrap();
    let truth = frame.instances.as_ref().unwrap();
    let id_of = |m: &hacr_types::Mask| {
        let i = (0..FRAME_SIZE * FRAME_SIZE)
            .find(|&i| m.pixels()[i] != 0)
            .unwrap();
        truth.ids[i]
    };
    // Prefer the smaller apple: only its mask comes back.
    let smaller = id_of(&all[1].mask);
    let mut target = TargetMasker::new(vec![smaller]);
    let got = target.instances(&frame, apple).unwrap();
    assert_eq!(got.len(), 1);
    assert_eq!(got[0].mask, all[1].mask);
    // A preferred instance that is not of the class asked for changes nothing.
    let table = ObjectClass::from_name("SideTable").unwrap();
    assert_eq!(
        target.instances(&frame, table).unwrap(),
        OracleMasker::new().instances(&frame, table).unwrap()
    );
    // With no preferred instance in view it is the oracle.
    assert_eq!(
        TargetMasker::new(vec![9999])
            .instances(&frame, apple)
            .unwrap(),
        all
    );
    let bare = Observation {
        instances: None,
        ..frame.clone()
    };
    assert!(matches!(
        target.instances(&bare, apple).unwrap_err(),
        MaskerError::NoInstances
    ));
}

#[test]
fn a_masker_named_on_a_command_line_is_the_oracle_a_missing_run_or_left_to_the_caller() {
    let (oracle, name) = AnyMasker::parse("oracle").unwrap().unwrap();
    assert!(matches!(oracle, AnyMasker::Oracle(_)) && name.contains("oracle"));
    // The same answers as the oracle itself.
    let world = world_with_two_apples();
    let frame = observe(&world);
    let apple = ObjectClass::from_name("Apple").unwrap();
    let mut any = oracle.clone();
    assert_eq!(
        any.instances(&frame, apple).unwrap(),
        OracleMasker::new().instances(&frame, apple).unwrap()
    );
    // A run without a masker names the file it looked for.
    let empty = tempfile::tempdir().unwrap();
    let err = AnyMasker::parse(&format!("learned:{}", empty.path().display()))
        .unwrap_err()
        .to_string();
    assert!(err.contains("masker"), "{err}");
    // Modes it does not know are the caller's ("target"), and an empty command is one of them.
    assert!(AnyMasker::parse("target").unwrap().is_none());
    assert!(AnyMasker::parse("external:  ").unwrap().is_none());
    let (external, name) = AnyMasker::parse("external:some-detector --fast")
        .unwrap()
        .unwrap();
    assert!(
        matches!(external, AnyMasker::External(_)) && name == "external (some-detector --fast)"
    );
}
