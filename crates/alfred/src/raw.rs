//! Serde mirror of `traj_data.json`, kept close to the file so errors can name its fields.
//!
//! Fields the project does not use (`images`, `votes`, generator bookkeeping in
//! `planner_action`) are skipped. Official files and the light copy (masks `null`, `images`
//! replaced by `num_images`) both parse.

use serde::Deserialize;

#[derive(Debug, Deserialize)]
pub(crate) struct RawTraj {
    pub task_id: String,
    pub task_type: Option<String>,
    pub pddl_params: Option<RawPddl>,
    pub plan: Option<RawPlan>,
    pub scene: RawScene,
    pub turk_annotations: RawAnns,
    pub num_images: Option<usize>,
    pub images: Option<Vec<serde::de::IgnoredAny>>,
}

#[derive(Debug, Deserialize)]
pub(crate) struct RawPddl {
    #[serde(default)]
    pub object_target: String,
    #[serde(default)]
    pub object_sliced: bool,
    #[serde(default)]
    pub parent_target: String,
    #[serde(default)]
    pub mrecep_target: String,
    #[serde(default)]
    pub toggle_target: String,
}

#[derive(Debug, Deserialize)]
pub(crate) struct RawPlan {
    pub high_pddl: Vec<RawHigh>,
    pub low_actions: Vec<RawLow>,
}

#[derive(Debug, Deserialize)]
pub(crate) struct RawHigh {
    pub high_idx: usize,
    pub discrete_action: RawHighAction,
    #[serde(default)]
    pub planner_action: Option<RawPlannerAction>,
}

#[derive(Debug, Deserialize)]
pub(crate) struct RawHighAction {
    pub action: String,
    #[serde(default)]
    pub args: Vec<String>,
}

#[derive(Debug, Deserialize)]
pub(crate) struct RawPlannerAction {
    #[serde(default)]
    pub location: Option<String>,
}

#[derive(Debug, Deserialize)]
pub(crate) struct RawLow {
    pub high_idx: usize,
    pub api_action: RawApiAction,
    pub discrete_action: RawLowAction,
}

#[derive(Debug, Deserialize)]
pub(crate) struct RawApiAction {
    #[serde(rename = "objectId", default)]
    pub object_id: Option<String>,
    #[serde(rename = "receptacleObjectId", default)]
    pub receptacle_object_id: Option<String>,
}

#[derive(Debug, Deserialize)]
pub(crate) struct RawLowAction {
    pub action: String,
    #[serde(default)]
    pub args: RawLowArgs,
}

#[derive(Debug, Default, Deserialize)]
pub(crate) struct RawLowArgs {
    #[serde(default)]
    pub bbox: Option<[i32; 4]>,
    #[serde(default)]
    pub point: Option<[i32; 2]>,
    #[serde(default)]
    pub mask: Option<Vec<[usize; 2]>>,
}

#[derive(Debug, Deserialize)]
pub(crate) struct RawScene {
    #[serde(default)]
    pub floor_plan: String,
    pub scene_num: i64,
    #[serde(default)]
    pub random_seed: Option<i64>,
    pub init_action: RawInitAction,
    #[serde(default)]
    pub object_poses: Vec<RawObjectPose>,
    #[serde(default)]
    pub object_toggles: Vec<RawToggle>,
    #[serde(default)]
    pub dirty_and_empty: Option<bool>,
}

#[derive(Debug, Deserialize)]
pub(crate) struct RawInitAction {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub rotation: f64,
    pub horizon: f64,
}

#[derive(Debug, Deserialize)]
pub(crate) struct RawObjectPose {
    #[serde(rename = "objectName")]
    pub object_name: String,
    pub position: RawXyz,
    pub rotation: RawXyz,
}

#[derive(Debug, Deserialize)]
pub(crate) struct RawXyz {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

#[derive(Debug, Deserialize)]
pub(crate) struct RawToggle {
    #[serde(rename = "objectType")]
    pub object_type: String,
    #[serde(rename = "isOn")]
    pub is_on: bool,
}

#[derive(Debug, Deserialize)]
pub(crate) struct RawAnns {
    pub anns: Vec<RawAnn>,
}

#[derive(Debug, Deserialize)]
pub(crate) struct RawAnn {
    pub task_desc: String,
    pub high_descs: Vec<String>,
}
