//! Synthetic ALFRED-format trajectories with template language: the embedded default data set
//! (used when no `--alfred` root is given) and the source of test fixtures.
//!
//! Every sentence comes from templates written for hacr; nothing is copied from ALFRED. The
//! plans follow ALFRED's subgoal grammar per task type and the low-level expansions of
//! alfred-facts.md §2.2, with objectIds in ALFRED's `Class|±XX.XX|±YY.YY|±ZZ.ZZ` form, some plans
//! without the final NoOp, and a few annotations with one instruction fewer than subgoals, so the
//! loader's fix-ups are exercised. Navigation actions are random and do not describe a real room.

use std::fs;
use std::path::Path;

use hacr_types::{ObjectClass, SeededRng, TaskType};

use crate::templates::{
    fill, goal_templates, goto_text, phrase, pick, pickup_text, put_text, special_text, CLEAN,
    COOL, HEAT, SLICE, TOGGLE,
};
use serde_json::{json, Value};

/// What to generate.
#[derive(Debug, Clone)]
pub struct SyntheticConfig {
    /// Trajectories per split, e.g. `[("train", 400), ("valid_seen", 60)]`.
    pub splits: Vec<(String, usize)>,
    /// Annotations per trajectory.
    pub annotations: usize,
    /// Seed of every random choice.
    pub seed: u64,
}

impl Default for SyntheticConfig {
    fn default() -> SyntheticConfig {
        SyntheticConfig {
            splits: vec![("train".into(), 600), ("valid_seen".into(), 80)],
            annotations: 3,
            seed: 7,
        }
    }
}

/// One generated trajectory: its key (`<task folder>/<trial>`) and its `traj_data.json` value.
#[derive(Debug, Clone)]
pub struct SyntheticTrajectory {
    /// Split name.
    pub split: String,
    /// `<task folder>/<trial_id>`.
    pub key: String,
    /// The file's content.
    pub json: Value,
}

const PICKABLE: &[&str] = &[
    "Apple",
    "Bread",
    "Potato",
    "Tomato",
    "Lettuce",
    "Egg",
    "Mug",
    "Cup",
    "Bowl",
    "Plate",
    "Pan",
    "Pot",
    "Knife",
    "ButterKnife",
    "Fork",
    "Spoon",
    "Spatula",
    "Ladle",
    "Kettle",
    "SoapBar",
    "Cloth",
    "DishSponge",
    "CellPhone",
    "KeyChain",
    "CreditCard",
    "RemoteControl",
    "Book",
    "Pencil",
    "Pen",
    "Vase",
    "Watch",
    "Candle",
    "AlarmClock",
    "CD",
    "Laptop",
    "Pillow",
    "TissueBox",
    "SprayBottle",
    "SoapBottle",
    "ToiletPaper",
    "WineBottle",
    "Newspaper",
    "Statue",
    "BaseballBat",
];
const RECEPTACLES: &[&str] = &[
    "CounterTop",
    "DiningTable",
    "SideTable",
    "CoffeeTable",
    "Desk",
    "Dresser",
    "Shelf",
    "Cabinet",
    "Drawer",
    "Fridge",
    "Microwave",
    "SinkBasin",
    "GarbageCan",
    "Sofa",
    "ArmChair",
    "Bed",
    "Safe",
    "Toilet",
    "Cart",
    "Ottoman",
    "StoveBurner",
    "BathtubBasin",
];

fn new_object_id(class: &str, rng: &mut SeededRng) -> String {
    let mut coord = || (rng.below(1200) as f64 - 600.0) / 100.0;
    let (x, y, z) = (coord(), coord().abs() / 4.0, coord());
    format!("{class}|{x:+06.2}|{y:+06.2}|{z:+06.2}")
}

/// A trajectory under construction.
struct Builder {
    high: Vec<Value>,
    low: Vec<Value>,
    // One list of alternative sentences per subgoal.
    sentences: Vec<Vec<String>>,
}

impl Builder {
    fn subgoal(&mut self, action: &str, args: &[&str], sentences: Vec<String>) -> usize {
        let idx = self.high.len();
        let args: Vec<String> = args.iter().map(|a| a.to_lowercase()).collect();
        self.high.push(json!({
            "high_idx": idx,
            "discrete_action": {"action": action, "args": args},
            "planner_action": {"action": action},
        }));
        self.sentences.push(sentences);
        idx
    }

    fn nav(&mut self, rng: &mut SeededRng, destination: &str) {
        let text = goto_text(rng, destination);
        let idx = self.subgoal("GotoLocation", &[destination], text);
        let loc = format!(
            "loc|{}|{}|{}|30",
            rng.below(20),
            rng.below(20),
            rng.below(4)
        );
        self.high[idx]["planner_action"]["location"] = json!(loc);
        let n = 1 + rng.below(14);
        for _ in 0..n {
            let action = [
                "MoveAhead_25",
                "MoveAhead_25",
                "MoveAhead_25",
                "RotateLeft_90",
                "RotateRight_90",
                "LookDown_15",
                "LookUp_15",
            ][rng.below(7)];
            let api = action.split('_').next().unwrap_or(action);
            self.low.push(json!({
                "high_idx": idx,
                "api_action": {"action": api, "forceAction": true},
                "discrete_action": {"action": action, "args": {}},
            }));
        }
    }

    fn act(&mut self, idx: usize, action: &str, object: &str, receptacle: Option<&str>) {
        let mut api = json!({"action": action, "objectId": object});
        if let Some(r) = receptacle {
            api["receptacleObjectId"] = json!(r);
        }
        self.low.push(json!({
            "high_idx": idx,
            "api_action": api,
            "discrete_action": {"action": action, "args": {"bbox": [100, 100, 140, 150], "point": [120, 125], "mask": null}},
        }));
    }
}

fn openable(class: &str) -> bool {
    ObjectClass::from_name(class)
        .map(|c| c.props().openable)
        .unwrap_or(false)
}

fn accepts(receptacle: &str, object: &str) -> bool {
    match (
        ObjectClass::from_name(receptacle),
        ObjectClass::from_name(object),
    ) {
        (Ok(r), Ok(o)) => r.accepts(o),
        _ => false,
    }
}

fn generate_one(rng: &mut SeededRng, task_type: TaskType, n_annotations: usize) -> (String, Value) {
    let mut b = Builder {
        high: vec![],
        low: vec![],
        sentences: vec![],
    };
    let heatable = [
        "Apple", "Potato", "Tomato", "Bread", "Mug", "Cup", "Egg", "Plate",
    ];
    let object = match task_type {
        TaskType::PickHeatThenPlace | TaskType::PickCoolThenPlace => pick(rng, &heatable),
        TaskType::PickCleanThenPlace => pick(
            rng,
            &[
                "Apple", "Mug", "Cup", "Bowl", "Pan", "Pot", "Knife", "Fork", "Spoon", "Spatula",
                "Ladle", "Plate", "Cloth", "SoapBar",
            ],
        ),
        TaskType::LookAtObjInLight => pick(
            rng,
            &[
                "Book",
                "CellPhone",
                "KeyChain",
                "Pencil",
                "Watch",
                "CD",
                "Vase",
                "AlarmClock",
                "RemoteControl",
                "Statue",
            ],
        ),
        TaskType::PickAndPlaceWithMovableRecep => pick(
            rng,
            &[
                "Pencil", "Pen", "Spoon", "Fork", "KeyChain", "Watch", "Apple", "Tomato", "Potato",
            ],
        ),
        _ => pick(rng, PICKABLE),
    };
    let candidates: Vec<&str> = RECEPTACLES
        .iter()
        .copied()
        .filter(|r| accepts(r, object))
        .collect();
    let start = pick(rng, &candidates);
    let mut target = pick(rng, &candidates);
    let mut object_id = new_object_id(object, rng);
    let start_id = object_id_for(start, rng);
    // Some tasks on sliceable objects start by slicing it, as ALFRED's sliced variants do.
    let sliceable = ObjectClass::from_name(object)
        .map(|c| c.props().sliceable)
        .unwrap_or(false);
    let sliced = sliceable
        && matches!(
            task_type,
            TaskType::PickAndPlaceSimple
                | TaskType::PickHeatThenPlace
                | TaskType::PickCoolThenPlace
        )
        && rng.below(3) == 0;
    if sliced {
        let knife = pick(rng, &["Knife", "ButterKnife"]);
        let knife_id = new_object_id(knife, rng);
        let counter_id = object_id_for("CounterTop", rng);
        b.nav(rng, "CounterTop");
        let text = pickup_text(rng, knife, "CounterTop");
        let i = b.subgoal("PickupObject", &[knife], text);
        b.act(i, "PickupObject", &knife_id, None);
        b.nav(rng, start);
        let text = special_text(rng, SLICE, object);
        let i = b.subgoal("SliceObject", &[object], text);
        b.act(i, "SliceObject", &object_id, None);
        b.nav(rng, "CounterTop");
        let text = put_text(rng, knife, "CounterTop");
        let i = b.subgoal("PutObject", &[knife, "CounterTop"], text);
        b.act(i, "PutObject", &knife_id, Some(&counter_id));
        object_id = format!("{object_id}|{object}Sliced_1");
    }
    let pickup = |b: &mut Builder,
                  rng: &mut SeededRng,
                  obj: &str,
                  obj_id: &str,
                  from: &str,
                  from_id: &str| {
        b.nav(rng, from);
        let text = pickup_text(rng, obj, from);
        let i = b.subgoal("PickupObject", &[obj], text);
        if openable(from) && rng.below(2) == 0 {
            b.act(i, "OpenObject", from_id, None);
            b.act(i, "PickupObject", obj_id, None);
            b.act(i, "CloseObject", from_id, None);
        } else {
            b.act(i, "PickupObject", obj_id, None);
        }
    };
    let put = |b: &mut Builder,
               rng: &mut SeededRng,
               obj: &str,
               obj_id: &str,
               into: &str,
               into_id: &str,
               walk: bool| {
        if walk {
            b.nav(rng, into);
        }
        let text = put_text(rng, obj, into);
        let i = b.subgoal("PutObject", &[obj, into], text);
        if openable(into) {
            b.act(i, "OpenObject", into_id, None);
            b.act(i, "PutObject", obj_id, Some(into_id));
            b.act(i, "CloseObject", into_id, None);
        } else {
            b.act(i, "PutObject", obj_id, Some(into_id));
        }
    };
    let mut mrecep = String::new();
    let mut toggle = String::new();
    pickup(&mut b, rng, object, &object_id, start, &start_id);
    match task_type {
        TaskType::PickHeatThenPlace
        | TaskType::PickCoolThenPlace
        | TaskType::PickCleanThenPlace => {
            let (appliance, subgoal, templates): (&str, &str, &[&str]) = match task_type {
                TaskType::PickHeatThenPlace => ("Microwave", "HeatObject", HEAT),
                TaskType::PickCoolThenPlace => ("Fridge", "CoolObject", COOL),
                _ => ("SinkBasin", "CleanObject", CLEAN),
            };
            let appliance_id = object_id_for(appliance, rng);
            b.nav(rng, appliance);
            let text = special_text(rng, templates, object);
            let i = b.subgoal(subgoal, &[object], text);
            match subgoal {
                "HeatObject" => {
                    for (a, r) in [
                        ("OpenObject", None),
                        ("PutObject", Some(appliance_id.as_str())),
                        ("CloseObject", None),
                        ("ToggleObjectOn", None),
                        ("ToggleObjectOff", None),
                        ("OpenObject", None),
                        ("PickupObject", None),
                        ("CloseObject", None),
                    ] {
                        let o = if matches!(a, "PutObject" | "PickupObject") {
                            object_id.as_str()
                        } else {
                            appliance_id.as_str()
                        };
                        b.act(i, a, o, r);
                    }
                }
                "CoolObject" => {
                    for (a, r) in [
                        ("OpenObject", None),
                        ("PutObject", Some(appliance_id.as_str())),
                        ("CloseObject", None),
                        ("OpenObject", None),
                        ("PickupObject", None),
                        ("CloseObject", None),
                    ] {
                        let o = if matches!(a, "PutObject" | "PickupObject") {
                            object_id.as_str()
                        } else {
                            appliance_id.as_str()
                        };
                        b.act(i, a, o, r);
                    }
                }
                _ => {
                    let faucet = object_id_for("Faucet", rng);
                    b.act(i, "PutObject", &object_id, Some(&appliance_id));
                    b.act(i, "ToggleObjectOn", &faucet, None);
                    b.act(i, "ToggleObjectOff", &faucet, None);
                    b.act(i, "PickupObject", &object_id, None);
                }
            }
            while target == appliance || !accepts(target, object) {
                target = pick(rng, &candidates);
            }
            let target_id = object_id_for(target, rng);
            put(&mut b, rng, object, &object_id, target, &target_id, true);
        }
        TaskType::LookAtObjInLight => {
            let lamp = pick(rng, &["DeskLamp", "FloorLamp"]);
            toggle = lamp.to_string();
            let lamp_id = object_id_for(lamp, rng);
            b.nav(rng, lamp);
            let text = special_text(rng, TOGGLE, lamp);
            let i = b.subgoal("ToggleObject", &[lamp], text);
            b.act(i, "ToggleObjectOn", &lamp_id, None);
        }
        TaskType::PickAndPlaceWithMovableRecep => {
            let container = pick(rng, &["Bowl", "Mug", "Cup", "Plate", "Pan", "Pot"]);
            let container = if accepts(container, object) {
                container
            } else {
                "Bowl"
            };
            mrecep = container.to_string();
            let container_id = new_object_id(container, rng);
            b.nav(rng, container);
            put(
                &mut b,
                rng,
                object,
                &object_id,
                container,
                &container_id,
                false,
            );
            let text = pickup_text(rng, container, "CounterTop");
            let i = b.subgoal("PickupObject", &[container], text);
            b.act(i, "PickupObject", &container_id, None);
            let targets: Vec<&str> = RECEPTACLES
                .iter()
                .copied()
                .filter(|r| accepts(r, container))
                .collect();
            let t = pick(rng, &targets);
            target = t;
            let target_id = object_id_for(t, rng);
            put(&mut b, rng, container, &container_id, t, &target_id, true);
        }
        TaskType::PickTwoObjAndPlace => {
            let target_id = object_id_for(target, rng);
            put(&mut b, rng, object, &object_id, target, &target_id, true);
            let second = new_object_id(object, rng);
            pickup(&mut b, rng, object, &second, start, &start_id);
            put(&mut b, rng, object, &second, target, &target_id, true);
        }
        TaskType::PickAndPlaceSimple => {
            let target_id = object_id_for(target, rng);
            put(&mut b, rng, object, &object_id, target, &target_id, true);
        }
    }
    // About one plan in six lacks the final NoOp, as in ALFRED.
    if rng.below(6) != 0 {
        let idx = b.high.len();
        b.high.push(json!({"high_idx": idx, "discrete_action": {"action": "NoOp", "args": []}, "planner_action": {"action": "End", "value": 1}}));
    }
    let goal_templates = goal_templates(task_type);
    let mut anns = Vec::new();
    for a in 0..n_annotations {
        let goal = fill(
            pick(rng, goal_templates),
            &[
                ("{o}", &phrase(object, rng)),
                ("{r}", &phrase(target, rng)),
                ("{m}", &phrase(&mrecep, rng)),
            ],
        );
        let mut descs: Vec<String> = b
            .sentences
            .iter()
            .map(|s| s[(a + rng.below(2)) % s.len()].clone())
            .collect();
        // Rarely, an annotator writes one instruction fewer than there are subgoals.
        if rng.below(40) == 0 {
            descs.pop();
        }
        anns.push(json!({"task_desc": goal, "high_descs": descs, "votes": [1, 1], "assignment_id": format!("synthetic_{a}")}));
    }
    let scene_num = 1 + rng.below(30) as i64;
    let folder = format!(
        "{}-{}{}-{}-{}-{}",
        task_type.alfred_name(),
        object,
        if sliced { "Sliced" } else { "" },
        if mrecep.is_empty() { "None" } else { &mrecep },
        if toggle.is_empty() { target } else { &toggle },
        scene_num
    );
    let trial = format!(
        "trial_T20260101_{:06}_{:06}",
        rng.below(1_000_000),
        rng.below(1_000_000)
    );
    let n_low = b.low.len();
    let json = json!({
        "task_id": trial,
        "task_type": task_type.alfred_name(),
        "pddl_params": {
            "object_target": object,
            "object_sliced": sliced,
            "parent_target": if task_type == TaskType::LookAtObjInLight { "" } else { target },
            "mrecep_target": mrecep,
            "toggle_target": toggle,
        },
        "plan": {"high_pddl": b.high, "low_actions": b.low},
        "scene": {
            "floor_plan": format!("FloorPlan{scene_num}"),
            "scene_num": scene_num,
            "random_seed": rng.below(1 << 30),
            "init_action": {"action": "TeleportFull", "x": -1.0, "y": 0.9, "z": 0.5, "rotation": 90, "horizon": 30, "rotateOnTeleport": true},
            "object_poses": [{"objectName": format!("{object}_0000abcd"), "position": {"x": 0.0, "y": 0.9, "z": 0.0}, "rotation": {"x": 0.0, "y": 0.0, "z": 0.0}}],
            "object_toggles": if toggle.is_empty() { json!([]) } else { json!([{"objectType": toggle, "isOn": false}]) },
            "dirty_and_empty": task_type == TaskType::PickCleanThenPlace,
        },
        "turk_annotations": {"anns": anns},
        "num_images": n_low * 6,
    });
    (format!("{folder}/{trial}"), json)
}

fn object_id_for(class: &str, rng: &mut SeededRng) -> String {
    match class {
        "SinkBasin" => format!("{}|SinkBasin", new_object_id("Sink", rng)),
        "BathtubBasin" => format!("{}|BathtubBasin", new_object_id("Bathtub", rng)),
        _ => new_object_id(class, rng),
    }
}

/// Generates the trajectories of every configured split, deterministically from the seed.
pub fn generate(config: &SyntheticConfig) -> Vec<SyntheticTrajectory> {
    let mut out = Vec::new();
    for (s, (split, n)) in config.splits.iter().enumerate() {
        let mut rng = SeededRng::derive(config.seed, s as u64);
        for i in 0..*n {
            let task_type = TaskType::ALL[i % TaskType::ALL.len()];
            let (key, json) = generate_one(&mut rng, task_type, config.annotations);
            out.push(SyntheticTrajectory {
                split: split.clone(),
                key,
                json,
            });
        }
    }
    out
}

/// Writes generated trajectories as an ALFRED root (`json_2.1.0/<split>/<key>/traj_data.json`
/// and `splits/oct21.json`, which also lists one absent `valid_unseen` entry).
pub fn write_root(root: &Path, trajectories: &[SyntheticTrajectory]) -> std::io::Result<()> {
    let mut splits = serde_json::Map::new();
    for t in trajectories {
        let dir = root.join("json_2.1.0").join(&t.split).join(&t.key);
        fs::create_dir_all(&dir)?;
        fs::write(
            dir.join("traj_data.json"),
            serde_json::to_vec_pretty(&t.json)?,
        )?;
        let n_anns = t.json["turk_annotations"]["anns"]
            .as_array()
            .map_or(0, |a| a.len());
        let entries = splits.entry(t.split.clone()).or_insert_with(|| json!([]));
        if let Some(list) = entries.as_array_mut() {
            for r in 0..n_anns {
                list.push(json!({"task": t.key, "repeat_idx": r}));
            }
        }
    }
    splits.insert(
        "valid_unseen".into(),
        json!([{"task": "pick_and_place_simple-Mug-None-Desk-308/trial_T20260101_000000_000000", "repeat_idx": 0}]),
    );
    fs::create_dir_all(root.join("splits"))?;
    fs::write(
        root.join("splits").join("oct21.json"),
        serde_json::to_vec_pretty(&Value::Object(splits))?,
    )
}
