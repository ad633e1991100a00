//! Procedural episodes as ALFRED `traj_data.json` files, with template language, so every level
//! can train on them through `hacr-alfred` exactly as on ALFRED's own files.
//!
//! An episode's file holds its task, ALFRED's high-level plan (with a final NoOp) and the
//! expert's low-level actions, each interaction with the target's `bbox` and `point` measured on
//! the rendered instance frame before the action; the scene block gives the start pose
//! (`init_action`) and the movable objects' poses. Annotations come from the templates of
//! `hacr_alfred::templates`, drawn from the seed: several phrasings per subgoal type and
//! synonyms for objects. Episodes whose index ends in 9 go to `valid_seen`, the rest to `train`.

use std::fs;
use std::path::Path;

use hacr_alfred::templates::{
    fill, goal_templates, goto_text, phrase, pick, pickup_text, put_text, special_text, CLEAN,
    COOL, HEAT, SLICE, TOGGLE,
};
use hacr_types::{
    Action, InteractionTarget, LowAction, PddlParams, SeededRng, SubgoalKind, TaskDescription,
    TaskType,
};
use serde_json::{json, Value};

use crate::expert::{ExpertTrajectory, ProceduralEpisode, Subgoal, Task};
use crate::render::render;
use crate::world::{Agent, ObjectHandle, World};

/// One exported episode.
#[derive(Debug, Clone, PartialEq)]
pub struct ExportedEpisode {
    /// `train` or `valid_seen`.
    pub split: String,
    /// `<task folder>/<trial id>`, the folder under the split.
    pub key: String,
    /// The `traj_data.json` content.
    pub json: Value,
    /// Its `task_id`.
    pub task_id: String,
    /// Its annotations' goals and instructions, as the JSON holds them.
    pub annotations: Vec<TaskDescription>,
}

/// A class name for the language: slices are spoken of by their whole (`AppleSliced` -> apple).
fn spoken(world: &World, h: ObjectHandle) -> String {
    world.object(h).class.base().name().to_string()
}

/// Where an object sits, for "pick the mug up from the table": its receptacle's class.
fn place_of(world: &World, h: ObjectHandle) -> String {
    match world.object(h).parent {
        Some(p) => world.object(p).class.name().to_string(),
        None => world.object(h).class.name().to_string(),
    }
}

/// The pixel box and centre of `h` in the 300 x 300 instance frame of the current pose.
fn bbox_and_point(world: &World, h: ObjectHandle) -> Option<([i32; 4], [i32; 2])> {
    let frame = render(world, world.agent.pose, 300, &world.palette());
    let want = h.instance_id();
    let (mut x0, mut y0, mut x1, mut y1) = (i32::MAX, i32::MAX, i32::MIN, i32::MIN);
    let (mut sx, mut sy, mut n) = (0i64, 0i64, 0i64);
    for (i, &id) in frame.instance.iter().enumerate() {
        if id == want {
            let (x, y) = ((i % 300) as i32, (i / 300) as i32);
            x0 = x0.min(x);
            y0 = y0.min(y);
            x1 = x1.max(x);
            y1 = y1.max(y);
            sx += i64::from(x);
            sy += i64::from(y);
            n += 1;
        }
    }
    (n > 0).then(|| ([x0, y0, x1, y1], [(sx / n) as i32, (sy / n) as i32]))
}

/// The `traj_data.json` of an episode the expert solved, with `annotations` annotations.
pub fn export_episode(
    episode: &ProceduralEpisode,
    trajectory: &ExpertTrajectory,
    seed: u64,
    index: usize,
    annotations: usize,
) -> ExportedEpisode {
    let task = &episode.task;
    let mut world = episode.world.clone();
    let mut rng = SeededRng::derive(seed ^ 0x6c61_6e67, index as u64);
    let start = world.agent;
    let object_poses = object_poses(&world);
    let mut high = Vec::new();
    let mut low = Vec::new();
    let mut sentences: Vec<Vec<String>> = Vec::new();
    let mut next_action = 0;
    for (k, &subgoal) in task.plan.iter().enumerate() {
        // Names and language are decided on the state at the start of the subgoal.
        let at = SubgoalAt {
            world: &world,
            trajectory,
            next_action,
            k,
        };
        let (args, text) = at.language(subgoal, &mut rng);
        // Replay this subgoal's actions, recording each with its measured target box.
        while next_action < trajectory.actions.len() && trajectory.actions[next_action].0 == k {
            let action = &trajectory.actions[next_action].1;
            low.push(low_action_json(&world, action, k));
            world
                .step(action)
                .expect("the expert's actions replay on their start state");
            next_action += 1;
        }
        high.push(high_action_json(&world, subgoal, k, &args));
        sentences.push(text);
    }
    let n = high.len();
    high.push(json!({"high_idx": n, "discrete_action": {"action": "NoOp", "args": []}, "planner_action": {"action": "End", "value": 1}}));
    let descriptions = describe(task, &sentences, annotations, &mut rng);
    let anns: Vec<Value> = descriptions
        .iter()
        .enumerate()
        .map(|(a, d)| json!({"task_desc": d.goal, "high_descs": d.instructions, "votes": [1, 1], "assignment_id": format!("procedural_{a}")}))
        .collect();
    let scene_num = 100_000 + index as i64;
    let folder = task_folder(task, scene_num);
    let trial = format!("trial_P{seed:06}_{index:06}");
    let n_low = low.len();
    let value = json!({
        "task_id": trial,
        "task_type": task.task_type.alfred_name(),
        "pddl_params": pddl_json(&task.params),
        "plan": {"high_pddl": high, "low_actions": low},
        "scene": scene_json(episode, &start, object_poses, scene_num),
        "turk_annotations": {"anns": anns},
        "num_images": n_low,
    });
    ExportedEpisode {
        split: if index % 10 == 9 {
            "valid_seen"
        } else {
            "train"
        }
        .to_string(),
        key: format!("{folder}/{trial}"),
        json: value,
        task_id: trial,
        annotations: descriptions,
    }
}

/// The `pddl_params` block of `params`, absent names empty.
fn pddl_json(p: &PddlParams) -> Value {
    json!({
        "object_target": name(&p.object_target),
        "object_sliced": p.object_sliced,
        "parent_target": name(&p.parent_target),
        "mrecep_target": name(&p.mrecep_target),
        "toggle_target": name(&p.toggle_target),
    })
}

/// A goal parameter as ALFRED writes it: the class name, or empty.
fn name(class: &Option<String>) -> String {
    class.clone().unwrap_or_default()
}

/// The `object_poses` of the scene block: every pickupable object, named by class and a tag of
/// its id.
fn object_poses(world: &World) -> Vec<Value> {
    world
        .handles()
        .filter(|&h| world.object(h).class.props().pickupable)
        .map(|h| {
            let o = world.object(h);
            let tag = hacr_types::fnv1a_64(o.id.as_bytes()) & 0xffff_ffff;
            json!({
                "objectName": format!("{}_{tag:08x}", o.class.name()),
                "position": {"x": o.position[0], "y": o.position[1], "z": o.position[2]},
                "rotation": {"x": 0.0, "y": 0.0, "z": 0.0},
            })
        })
        .collect()
}

/// Subgoal `k` of a plan at its start: the world then, and where its actions start in the
/// expert's trajectory.
struct SubgoalAt<'a> {
    world: &'a World,
    trajectory: &'a ExpertTrajectory,
    next_action: usize,
    k: usize,
}

impl SubgoalAt<'_> {
    /// The object the subgoal's first `kind` action is about (see [`low_target`]).
    fn target(&self, kind: Option<LowAction>) -> Option<ObjectHandle> {
        low_target(self.world, self.trajectory, self.next_action, self.k, kind)
    }

    /// The class the held object is spoken of by, or `Object` when nothing is held.
    fn held(&self) -> String {
        self.world
            .agent
            .held
            .map_or("Object".to_string(), |h| spoken(self.world, h))
    }

    /// The subgoal's arguments (class names) and its alternative instructions.
    fn language(&self, subgoal: Subgoal, rng: &mut SeededRng) -> (Vec<String>, Vec<String>) {
        let world = self.world;
        match subgoal {
            Subgoal::Goto(_) => {
                // ALFRED names the place to go to: the receptacle a movable object is on.
                let place = match self.target(None) {
                    Some(h) if world.object(h).class.props().pickupable => place_of(world, h),
                    Some(h) => world.object(h).class.name().to_string(),
                    None => "Floor".to_string(),
                };
                (vec![place.clone()], goto_text(rng, &place))
            }
            Subgoal::Pickup(_) => {
                let h = self
                    .target(Some(LowAction::Pickup))
                    .expect("a pickup has a target");
                let (o, from) = (spoken(world, h), place_of(world, h));
                (vec![o.clone()], pickup_text(rng, &o, &from))
            }
            Subgoal::Put(_) => {
                let held = self.held();
                let r = self
                    .target(Some(LowAction::Put))
                    .map_or("CounterTop".to_string(), |h| {
                        world.object(h).class.name().to_string()
                    });
                (vec![held.clone(), r.clone()], put_text(rng, &held, &r))
            }
            Subgoal::Slice(_) => {
                let h = self
                    .target(Some(LowAction::Slice))
                    .expect("a slice has a target");
                let o = spoken(world, h);
                (vec![o.clone()], special_text(rng, SLICE, &o))
            }
            Subgoal::Clean(_) | Subgoal::Heat(_) | Subgoal::Cool(_) => {
                let held = self.held();
                let templates = match subgoal.kind() {
                    SubgoalKind::Clean => CLEAN,
                    SubgoalKind::Heat => HEAT,
                    _ => COOL,
                };
                (vec![held.clone()], special_text(rng, templates, &held))
            }
            Subgoal::Toggle(_) => {
                let h = self
                    .target(Some(LowAction::ToggleOn))
                    .expect("a toggle has a target");
                let lamp = world.object(h).class.name().to_string();
                (vec![lamp.clone()], special_text(rng, TOGGLE, &lamp))
            }
        }
    }
}

/// The `low_actions` entry of `action` of subgoal `k`, its target's box measured on `world`
/// before the action.
fn low_action_json(world: &World, action: &Action, k: usize) -> Value {
    let mut api = json!({"action": action.kind.alfred_name().split('_').next().unwrap_or("")});
    let mut discrete_args = json!({});
    if let Some(InteractionTarget::ObjectId(id)) = &action.target {
        if let Some(h) = world.find(id) {
            if action.kind == LowAction::Put {
                let held = world.agent.held.map(|x| world.object(x).id.clone());
                api["objectId"] = json!(held);
                api["receptacleObjectId"] = json!(id);
            } else {
                api["objectId"] = json!(id);
            }
            let (bbox, point) = bbox_and_point(world, h)
                .map_or((Value::Null, Value::Null), |(b, p)| (json!(b), json!(p)));
            discrete_args = json!({"bbox": bbox, "point": point, "mask": null});
        }
    } else {
        api["forceAction"] = json!(true);
    }
    json!({
        "high_idx": k,
        "api_action": api,
        "discrete_action": {"action": action.kind.alfred_name(), "args": discrete_args},
    })
}

/// The `high_pddl` entry of subgoal `k` with `args`; a GotoLocation's location is where the
/// agent stands in `world`, at the subgoal's end.
fn high_action_json(world: &World, subgoal: Subgoal, k: usize, args: &[String]) -> Value {
    let args: Vec<String> = args.iter().map(|a| a.to_lowercase()).collect();
    let mut planner = json!({"action": subgoal.kind().alfred_name()});
    if subgoal.kind() == SubgoalKind::Goto {
        let p = world.agent.pose;
        planner["location"] = json!(format!(
            "loc|{}|{}|{}|{}",
            p.gx,
            p.gz,
            p.rotation / 90,
            p.horizon
        ));
    }
    json!({
        "high_idx": k,
        "discrete_action": {"action": subgoal.kind().alfred_name(), "args": args},
        "planner_action": planner,
    })
}

/// `annotations` annotations of `task`: a goal from the task type's templates and, per
/// subgoal, one of its alternative `sentences`.
fn describe(
    task: &Task,
    sentences: &[Vec<String>],
    annotations: usize,
    rng: &mut SeededRng,
) -> Vec<TaskDescription> {
    let p = &task.params;
    (0..annotations)
        .map(|a| {
            let goal = fill(
                pick(rng, goal_templates(task.task_type)),
                &[
                    ("{o}", &phrase(&name(&p.object_target), rng)),
                    ("{r}", &phrase(&name(&p.parent_target), rng)),
                    ("{m}", &phrase(&name(&p.mrecep_target), rng)),
                ],
            );
            let instructions: Vec<String> = sentences
                .iter()
                .map(|s| s[(a + rng.below(2)) % s.len()].clone())
                .collect();
            TaskDescription { goal, instructions }
        })
        .collect()
}

/// ALFRED's task folder name of `task` in scene `scene_num`.
fn task_folder(task: &Task, scene_num: i64) -> String {
    let p = &task.params;
    format!(
        "{}-{}{}-{}-{}-{}",
        task.task_type.alfred_name(),
        name(&p.object_target),
        if p.object_sliced { "Sliced" } else { "" },
        p.mrecep_target.as_deref().unwrap_or("None"),
        if task.task_type == TaskType::LookAtObjInLight {
            name(&p.toggle_target)
        } else {
            name(&p.parent_target)
        },
        scene_num
    )
}

/// The `scene` block: the floor plan, the agent's start and the movable objects' poses.
fn scene_json(
    episode: &ProceduralEpisode,
    start: &Agent,
    object_poses: Vec<Value>,
    scene_num: i64,
) -> Value {
    json!({
        "floor_plan": format!("Procedural{:?}{}", episode.room, episode.room_seed),
        "scene_num": scene_num,
        "random_seed": (episode.room_seed & 0x3fff_ffff) as i64,
        "init_action": {
            "action": "TeleportFull",
            "x": f64::from(start.pose.gx) * 0.25,
            "y": start.body_y,
            "z": f64::from(start.pose.gz) * 0.25,
            "rotation": start.pose.rotation,
            "horizon": start.pose.horizon,
            "rotateOnTeleport": true,
        },
        "object_poses": object_poses,
        "object_toggles": [],
        "dirty_and_empty": false,
    })
}

/// The object subgoal `k` is about: the target of its first `kind` action (its actions start at
/// `from`; any interaction when `kind` is `None`), or for a navigation subgoal the target of the
/// next interaction after it.
fn low_target(
    world: &World,
    trajectory: &ExpertTrajectory,
    from: usize,
    k: usize,
    kind: Option<LowAction>,
) -> Option<ObjectHandle> {
    trajectory.actions[from..]
        .iter()
        .find_map(|(i, a)| match &a.target {
            Some(InteractionTarget::ObjectId(id))
                if *i > k || *i == k && kind.is_none_or(|want| a.kind == want) =>
            {
                world.find(id)
            }
            _ => None,
        })
}

/// Writes exported episodes as an ALFRED root: `json_2.1.0/<split>/<key>/traj_data.json` and
/// `splits/oct21.json` listing every annotation. Each file is written to a temporary name and
/// renamed.
pub fn write_episodes(root: &Path, episodes: &[ExportedEpisode]) -> std::io::Result<()> {
    let mut splits = serde_json::Map::new();
    for e in episodes {
        let dir = root.join("json_2.1.0").join(&e.split).join(&e.key);
        fs::create_dir_all(&dir)?;
        write_atomic(
            &dir.join("traj_data.json"),
            &serde_json::to_vec_pretty(&e.json)?,
        )?;
        let n = e.json["turk_annotations"]["anns"]
            .as_array()
            .map_or(0, Vec::len);
        let list = splits.entry(e.split.clone()).or_insert_with(|| json!([]));
        if let Some(list) = list.as_array_mut() {
            for r in 0..n {
                list.push(json!({"task": e.key, "repeat_idx": r}));
            }
        }
    }
    fs::create_dir_all(root.join("splits"))?;
    write_atomic(
        &root.join("splits").join("oct21.json"),
        &serde_json::to_vec_pretty(&Value::Object(splits))?,
    )
}

fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let tmp = path.with_extension("json.tmp");
    fs::write(&tmp, bytes)?;
    fs::rename(&tmp, path)
}
