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

impl SyntheticConfig {
    /// `train` trajectories of the train split and `valid` of valid_seen, three annotations
    /// each, every random choice drawn from `seed`.
    pub fn train_valid(train: usize, valid: usize, seed: u64) -> SyntheticConfig {
        SyntheticConfig {
            splits: vec![("train".into(), train), ("valid_seen".into(), valid)],
            annotations: 3,
            seed,
        }
    }
}

impl Default for SyntheticConfig {
    /// The embedded set: 600 train and 80 valid_seen trajectories of seed 7.
    fn default() -> SyntheticConfig {
        SyntheticConfig::train_valid(600, 80, 7)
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

    /// Walks to `from` and picks `obj` up, opening and closing `from` about half the times it
    /// opens.
    fn pickup(&mut self, rng: &mut SeededRng, obj: &str, obj_id: &str, from: &str, from_id: &str) {
        self.nav(rng, from);
        let text = pickup_text(rng, obj, from);
        let i = self.subgoal("PickupObject", &[obj], text);
        if openable(from) && rng.below(2) == 0 {
            self.act(i, "OpenObject", from_id, None);
            self.act(i, "PickupObject", obj_id, None);
            self.act(i, "CloseObject", from_id, None);
        } else {
            self.act(i, "PickupObject", obj_id, None);
        }
    }

    /// Puts the held `obj` in or on `into` where the agent stands, opening and closing `into`
    /// if it opens.
    fn put(&mut self, rng: &mut SeededRng, obj: &str, obj_id: &str, into: &str, into_id: &str) {
        let text = put_text(rng, obj, into);
        let i = self.subgoal("PutObject", &[obj, into], text);
        if openable(into) {
            self.act(i, "OpenObject", into_id, None);
            self.act(i, "PutObject", obj_id, Some(into_id));
            self.act(i, "CloseObject", into_id, None);
        } else {
            self.act(i, "PutObject", obj_id, Some(into_id));
        }
    }

    /// Walks to `into` and puts the held `obj` there.
    fn carry(&mut self, rng: &mut SeededRng, obj: &str, obj_id: &str, into: &str, into_id: &str) {
        self.nav(rng, into);
        self.put(rng, obj, obj_id, into, into_id);
    }

    /// The opening of a sliced task: fetch a knife from a counter, slice `object` at `start`,
    /// put the knife back. Returns the objectId of the slice the task goes on with.
    fn slice_first(
        &mut self,
        rng: &mut SeededRng,
        object: &str,
        object_id: &str,
        start: &str,
    ) -> String {
        let knife = pick(rng, &["Knife", "ButterKnife"]);
        let knife_id = new_object_id(knife, rng);
        let counter_id = object_id_for("CounterTop", rng);
        self.nav(rng, "CounterTop");
        let text = pickup_text(rng, knife, "CounterTop");
        let i = self.subgoal("PickupObject", &[knife], text);
        self.act(i, "PickupObject", &knife_id, None);
        self.nav(rng, start);
        let text = special_text(rng, SLICE, object);
        let i = self.subgoal("SliceObject", &[object], text);
        self.act(i, "SliceObject", object_id, None);
        self.nav(rng, "CounterTop");
        let text = put_text(rng, knife, "CounterTop");
        let i = self.subgoal("PutObject", &[knife, "CounterTop"], text);
        self.act(i, "PutObject", &knife_id, Some(&counter_id));
        format!("{object_id}|{object}Sliced_1")
    }

    /// Heats, cools or cleans the held `object` in the appliance of `task_type`; returns the
    /// appliance's class.
    fn change_state(
        &mut self,
        rng: &mut SeededRng,
        task_type: TaskType,
        object: &str,
        object_id: &str,
    ) -> &'static str {
        let (appliance, subgoal, templates): (&str, &str, &[&str]) = match task_type {
            TaskType::PickHeatThenPlace => ("Microwave", "HeatObject", HEAT),
            TaskType::PickCoolThenPlace => ("Fridge", "CoolObject", COOL),
            _ => ("SinkBasin", "CleanObject", CLEAN),
        };
        let appliance_id = object_id_for(appliance, rng);
        self.nav(rng, appliance);
        let text = special_text(rng, templates, object);
        let i = self.subgoal(subgoal, &[object], text);
        match subgoal {
            "HeatObject" => self.appliance_cycle(
                i,
                object_id,
                &appliance_id,
                &[
                    "OpenObject",
                    "PutObject",
                    "CloseObject",
                    "ToggleObjectOn",
                    "ToggleObjectOff",
                    "OpenObject",
                    "PickupObject",
                    "CloseObject",
                ],
            ),
            "CoolObject" => self.appliance_cycle(
                i,
                object_id,
                &appliance_id,
                &[
                    "OpenObject",
                    "PutObject",
                    "CloseObject",
                    "OpenObject",
                    "PickupObject",
                    "CloseObject",
                ],
            ),
            _ => {
                let faucet = object_id_for("Faucet", rng);
                self.act(i, "PutObject", object_id, Some(&appliance_id));
                self.act(i, "ToggleObjectOn", &faucet, None);
                self.act(i, "ToggleObjectOff", &faucet, None);
                self.act(i, "PickupObject", object_id, None);
            }
        }
        appliance
    }

    /// Actions of subgoal `i` on an appliance: a put or pickup acts on the object (a put into
    /// the appliance), every other action on the appliance.
    fn appliance_cycle(&mut self, i: usize, object_id: &str, appliance_id: &str, actions: &[&str]) {
        for &a in actions {
            let (o, r) = match a {
                "PutObject" => (object_id, Some(appliance_id)),
                "PickupObject" => (object_id, None),
                _ => (appliance_id, None),
            };
            self.act(i, a, o, r);
        }
    }

    /// Walks to a lamp and switches it on; returns the lamp's class.
    fn light(&mut self, rng: &mut SeededRng) -> &'static str {
        let lamp = pick(rng, &["DeskLamp", "FloorLamp"]);
        let lamp_id = object_id_for(lamp, rng);
        self.nav(rng, lamp);
        let text = special_text(rng, TOGGLE, lamp);
        let i = self.subgoal("ToggleObject", &[lamp], text);
        self.act(i, "ToggleObjectOn", &lamp_id, None);
        lamp
    }

    /// Puts the held `object` into a movable container, picks the container up and carries it
    /// to a receptacle; returns the container's class and the receptacle's.
    fn carry_in_container(
        &mut self,
        rng: &mut SeededRng,
        object: &str,
        object_id: &str,
    ) -> (&'static str, &'static str) {
        let container = pick(rng, &["Bowl", "Mug", "Cup", "Plate", "Pan", "Pot"]);
        let container = if accepts(container, object) {
            container
        } else {
            "Bowl"
        };
        let container_id = new_object_id(container, rng);
        self.nav(rng, container);
        self.put(rng, object, object_id, container, &container_id);
        let text = pickup_text(rng, container, "CounterTop");
        let i = self.subgoal("PickupObject", &[container], text);
        self.act(i, "PickupObject", &container_id, None);
        let target = pick(rng, &receptacles_for(container));
        let target_id = object_id_for(target, rng);
        self.carry(rng, container, &container_id, target, &target_id);
        (container, target)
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

/// Objects of heat and cool tasks.
const HEATABLE: &[&str] = &[
    "Apple", "Potato", "Tomato", "Bread", "Mug", "Cup", "Egg", "Plate",
];
/// Objects of clean tasks.
const CLEANABLE: &[&str] = &[
    "Apple", "Mug", "Cup", "Bowl", "Pan", "Pot", "Knife", "Fork", "Spoon", "Spatula", "Ladle",
    "Plate", "Cloth", "SoapBar",
];
/// Objects of look-at-in-light tasks.
const LOOKABLE: &[&str] = &[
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
];
/// Objects of movable-receptacle tasks.
const CONTAINABLE: &[&str] = &[
    "Pencil", "Pen", "Spoon", "Fork", "KeyChain", "Watch", "Apple", "Tomato", "Potato",
];

/// The object of a task of `task_type`, drawn from the classes that suit it.
fn task_object(rng: &mut SeededRng, task_type: TaskType) -> &'static str {
    match task_type {
        TaskType::PickHeatThenPlace | TaskType::PickCoolThenPlace => pick(rng, HEATABLE),
        TaskType::PickCleanThenPlace => pick(rng, CLEANABLE),
        TaskType::LookAtObjInLight => pick(rng, LOOKABLE),
        TaskType::PickAndPlaceWithMovableRecep => pick(rng, CONTAINABLE),
        _ => pick(rng, PICKABLE),
    }
}

/// Whether a task starts by slicing its object, as ALFRED's sliced variants do: about one in
/// three simple, heat and cool tasks on a sliceable object.
fn starts_sliced(rng: &mut SeededRng, task_type: TaskType, object: &str) -> bool {
    let sliceable = ObjectClass::from_name(object)
        .map(|c| c.props().sliceable)
        .unwrap_or(false);
    sliceable
        && matches!(
            task_type,
            TaskType::PickAndPlaceSimple
                | TaskType::PickHeatThenPlace
                | TaskType::PickCoolThenPlace
        )
        && rng.below(3) == 0
}

/// Receptacles of [`RECEPTACLES`] that accept `object`.
fn receptacles_for(object: &str) -> Vec<&'static str> {
    RECEPTACLES
        .iter()
        .copied()
        .filter(|r| accepts(r, object))
        .collect()
}

/// What a generated task is about, as its goal and folder name it.
struct Chosen<'a> {
    task_type: TaskType,
    object: &'a str,
    /// The final receptacle.
    target: &'a str,
    sliced: bool,
    /// The movable receptacle, or empty.
    mrecep: String,
    /// The lamp, or empty.
    toggle: String,
}

/// One trajectory of `task_type` with `n_annotations` annotations: its key and its JSON.
fn generate_one(rng: &mut SeededRng, task_type: TaskType, n_annotations: usize) -> (String, Value) {
    let mut b = Builder {
        high: vec![],
        low: vec![],
        sentences: vec![],
    };
    let object = task_object(rng, task_type);
    let candidates = receptacles_for(object);
    let start = pick(rng, &candidates);
    let mut target = pick(rng, &candidates);
    let mut object_id = new_object_id(object, rng);
    let start_id = object_id_for(start, rng);
    let sliced = starts_sliced(rng, task_type, object);
    if sliced {
        object_id = b.slice_first(rng, object, &object_id, start);
    }
    let mut mrecep = String::new();
    let mut toggle = String::new();
    b.pickup(rng, object, &object_id, start, &start_id);
    match task_type {
        TaskType::PickHeatThenPlace
        | TaskType::PickCoolThenPlace
        | TaskType::PickCleanThenPlace => {
            let appliance = b.change_state(rng, task_type, object, &object_id);
            while target == appliance || !accepts(target, object) {
                target = pick(rng, &candidates);
            }
            let target_id = object_id_for(target, rng);
            b.carry(rng, object, &object_id, target, &target_id);
        }
        TaskType::LookAtObjInLight => toggle = b.light(rng).to_string(),
        TaskType::PickAndPlaceWithMovableRecep => {
            let (container, t) = b.carry_in_container(rng, object, &object_id);
            mrecep = container.to_string();
            target = t;
        }
        TaskType::PickTwoObjAndPlace => {
            let target_id = object_id_for(target, rng);
            b.carry(rng, object, &object_id, target, &target_id);
            let second = new_object_id(object, rng);
            b.pickup(rng, object, &second, start, &start_id);
            b.carry(rng, object, &second, target, &target_id);
        }
        TaskType::PickAndPlaceSimple => {
            let target_id = object_id_for(target, rng);
            b.carry(rng, object, &object_id, target, &target_id);
        }
    }
    // About one plan in six lacks the final NoOp, as in ALFRED.
    if rng.below(6) != 0 {
        let idx = b.high.len();
        b.high.push(json!({"high_idx": idx, "discrete_action": {"action": "NoOp", "args": []}, "planner_action": {"action": "End", "value": 1}}));
    }
    let chosen = Chosen {
        task_type,
        object,
        target,
        sliced,
        mrecep,
        toggle,
    };
    let anns = annotations(rng, &chosen, &b.sentences, n_annotations);
    trajectory_json(rng, &chosen, b, anns)
}

/// `n_annotations` annotations: a goal from the task type's templates and, per subgoal, one of
/// its alternative `sentences` (rarely one instruction fewer than there are subgoals).
fn annotations(
    rng: &mut SeededRng,
    chosen: &Chosen<'_>,
    sentences: &[Vec<String>],
    n_annotations: usize,
) -> Vec<Value> {
    let goal_templates = goal_templates(chosen.task_type);
    let mut anns = Vec::new();
    for a in 0..n_annotations {
        let goal = fill(
            pick(rng, goal_templates),
            &[
                ("{o}", &phrase(chosen.object, rng)),
                ("{r}", &phrase(chosen.target, rng)),
                ("{m}", &phrase(&chosen.mrecep, rng)),
            ],
        );
        let mut descs: Vec<String> = sentences
            .iter()
            .map(|s| s[(a + rng.below(2)) % s.len()].clone())
            .collect();
        // Rarely, an annotator writes one instruction fewer than there are subgoals.
        if rng.below(40) == 0 {
            descs.pop();
        }
        anns.push(json!({"task_desc": goal, "high_descs": descs, "votes": [1, 1], "assignment_id": format!("synthetic_{a}")}));
    }
    anns
}

/// The key (`<task folder>/<trial>`) and `traj_data.json` of a generated task with its plan
/// and annotations; the scene number, trial id and random seed are drawn here.
fn trajectory_json(
    rng: &mut SeededRng,
    chosen: &Chosen<'_>,
    b: Builder,
    anns: Vec<Value>,
) -> (String, Value) {
    let Chosen {
        task_type,
        object,
        target,
        sliced,
        ref mrecep,
        ref toggle,
    } = *chosen;
    let scene_num = 1 + rng.below(30) as i64;
    let folder = format!(
        "{}-{}{}-{}-{}-{}",
        task_type.alfred_name(),
        object,
        if sliced { "Sliced" } else { "" },
        if mrecep.is_empty() { "None" } else { mrecep },
        if toggle.is_empty() { target } else { toggle },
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
