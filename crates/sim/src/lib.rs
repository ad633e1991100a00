//! The embedded household simulator of hacr: a world that follows ALFRED's rules, so every level
//! can be trained and scored without AI2-THOR.
//!
//! Built so far: the world state on ALFRED's 0.25 m grid ([`World`]), the 12 actions with
//! ALFRED's rules and a typed [`ActionFailure`](hacr_types::ActionFailure) for every refusal
//! ([`World::step`]), targets given by objectId or by a 300x300 mask resolved with ALFRED's IoU
//! rule ([`resolve_mask`]) over the rendered instances, ALFRED's `visible` flag computed
//! geometrically ([`is_visible`]), a software renderer giving RGB, depth and instance ids
//! ([`render`]), the goal conditions of the seven task types ([`goal_progress`]), the episode
//! metrics ([`Metrics`]), panoramic views ([`panorama`]), seeded rooms of ALFRED's four room
//! types ([`generate_room`]), tasks and the expert planner ([`procedural_episode`],
//! [`run_expert`]), traj_data export ([`export_episode`]), the `Environment` trait of hacr-types
//! with ALFRED's episode budget ([`SimEnvironment`], [`SimEpisode`]), and ALFRED replica scenes
//! rebuilt from trajectory files ([`floor_plans`], [`replica_world`]; ALFRED's layouts of
//! reachable positions add free cells, [`floor_plans_with_layouts`], [`read_layout`]) with the
//! recorded experts replayed in them ([`replay`], [`replay_with`], [`step_view`]).
//!
//! ```
//! use hacr_sim::{Grid, World};
//! use hacr_types::{Action, LowAction, ObjectClass, Pose};
//!
//! let pose = Pose { gx: 0, gz: 0, rotation: 0, horizon: 30 };
//! let mut world = World::new(Grid::open(-2, -2, 5, 5), pose, 0.9);
//! let apple = world.add_object(
//!     "Apple|+00.00|+00.90|+00.50",
//!     ObjectClass::from_name("Apple").unwrap(),
//!     [0.0, 0.9, 0.5],
//!     [0.05, 0.05, 0.05],
//! );
//! world.step(&Action::on_object(LowAction::Pickup, "Apple|+00.00|+00.90|+00.50")).unwrap();
//! assert_eq!(world.agent.held, Some(apple));
//! assert!(world.step(&Action::plain(LowAction::LookUp)).is_ok());
//! world.check_invariants().unwrap();
//! ```
//!
//! This crate knows nothing of policies or tensors.

mod appearance;
mod bench;
mod diagnose;
mod env;
mod expert;
mod export;
mod goals;
mod layouts;
mod mask_rule;
mod metrics;
mod procedural;
mod reach;
mod render;
mod replay;
mod replica;
mod rules;
mod subgoal;
mod visibility;
mod world;

pub use appearance::{colour_lookup_score, LookupScore};
pub use bench::{time_rooms, RoomTiming, SimBench};
pub use diagnose::{classes_in_view, step_view, view_line, StepView};
pub use env::{EnvError, ExpertPlan, ProceduralError, SimEnvironment, SimEpisode};
pub use expert::{
    procedural_episode, run_expert, sample_task, ExpertError, ExpertTrajectory, ProceduralEpisode,
    Subgoal, Target, Task,
};
pub use export::{export_episode, write_episodes, ExportedEpisode};
pub use goals::goal_progress;
pub use layouts::{layout_cells, layout_file, read_layout, LayoutError, LayoutProblem};
pub use mask_rule::resolve_mask;
pub use metrics::{EpisodeResult, Metrics};
pub use procedural::{generate_room, movable_half_size, object_id, ProceduralRoom, RoomType};
pub use reach::{
    navigation_distance, shortest_path, shortest_path_to, within_reach, MIN_REACH_DISTANCE,
};
pub use render::{
    panorama, panorama_rgb, render, render_instances, render_rgb, render_sight, side_by_side,
    Frame, Palette,
};
pub use replay::{
    object_at_point, replay, replay_prefix, replay_with, Replay, ReplayFailure, ReplayStep,
    ReplicaError, Replicas, POINT_TOLERANCE_PX,
};
pub use replica::{
    camera_check, fixed_half_size, floor_plans, floor_plans_with_layouts, free_cells_line,
    id_position, replica_world, start_pose, CameraCheck, FixedBox, FloorPlan, LayoutUse,
};
pub use subgoal::SubgoalCondition;
pub use visibility::{camera_axes, in_sight, is_visible, project, why_hidden, Hidden};
pub use world::{
    Agent, Cell, Grid, ObjectHandle, ObjectState, SimObject, World, CAMERA_HEIGHT, FIELD_OF_VIEW,
    HORIZON_RANGE, VISIBILITY_DISTANCE, WALL_HEIGHT,
};
