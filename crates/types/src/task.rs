//! Task types, PDDL parameters and the language of a task.

use serde::{Deserialize, Serialize};

use crate::TypesError;

/// ALFRED's seven task types.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum TaskType {
    /// `pick_and_place_simple`.
    PickAndPlaceSimple,
    /// `pick_two_obj_and_place`.
    PickTwoObjAndPlace,
    /// `look_at_obj_in_light`.
    LookAtObjInLight,
    /// `pick_clean_then_place_in_recep`.
    PickCleanThenPlace,
    /// `pick_heat_then_place_in_recep`.
    PickHeatThenPlace,
    /// `pick_cool_then_place_in_recep`.
    PickCoolThenPlace,
    /// `pick_and_place_with_movable_recep`.
    PickAndPlaceWithMovableRecep,
}

impl TaskType {
    /// All seven, in ALFRED's table order.
    pub const ALL: [TaskType; 7] = [
        TaskType::PickAndPlaceSimple,
        TaskType::PickTwoObjAndPlace,
        TaskType::LookAtObjInLight,
        TaskType::PickCleanThenPlace,
        TaskType::PickHeatThenPlace,
        TaskType::PickCoolThenPlace,
        TaskType::PickAndPlaceWithMovableRecep,
    ];

    /// The name in `traj_data.json`'s `task_type`.
    pub fn alfred_name(self) -> &'static str {
        match self {
            TaskType::PickAndPlaceSimple => "pick_and_place_simple",
            TaskType::PickTwoObjAndPlace => "pick_two_obj_and_place",
            TaskType::LookAtObjInLight => "look_at_obj_in_light",
            TaskType::PickCleanThenPlace => "pick_clean_then_place_in_recep",
            TaskType::PickHeatThenPlace => "pick_heat_then_place_in_recep",
            TaskType::PickCoolThenPlace => "pick_cool_then_place_in_recep",
            TaskType::PickAndPlaceWithMovableRecep => "pick_and_place_with_movable_recep",
        }
    }

    /// Parses a `task_type` value.
    pub fn from_alfred(name: &str) -> Result<TaskType, TypesError> {
        TaskType::ALL
            .into_iter()
            .find(|t| t.alfred_name() == name)
            .ok_or_else(|| TypesError::UnknownName {
                vocabulary: "task type",
                name: name.to_string(),
            })
    }
}

/// `pddl_params`: the goal's arguments. Empty strings in the file become `None`.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct PddlParams {
    /// Base class to manipulate (`object_target`).
    pub object_target: Option<String>,
    /// Whether the target must be sliced (`object_sliced`).
    pub object_sliced: bool,
    /// Final receptacle class (`parent_target`).
    pub parent_target: Option<String>,
    /// Movable container (`mrecep_target`).
    pub mrecep_target: Option<String>,
    /// Lamp for look-at tasks (`toggle_target`).
    pub toggle_target: Option<String>,
}

/// The language of one annotation: a goal sentence and one instruction per non-NoOp subgoal.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct TaskDescription {
    /// `task_desc`.
    pub goal: String,
    /// `high_descs`, in subgoal order.
    pub instructions: Vec<String>,
}
