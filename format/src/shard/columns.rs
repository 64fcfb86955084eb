//! The shard column names, one constant each, in the order of `schemas/shard-v1.json` (a test checks
//! them against it); the writer, the views and the readers of shards use them.

/// `sample_id`: Row id, unique in the dataset.
pub const SAMPLE_ID: &str = "sample_id";
/// `episode_id`: Episode id.
pub const EPISODE_ID: &str = "episode_id";
/// `source`: Source name.
pub const SOURCE: &str = "source";
/// `domain`: Domain (human, robot, sim).
pub const DOMAIN: &str = "domain";
/// `embodiment_id`: Codebook embodiment id.
pub const EMBODIMENT_ID: &str = "embodiment_id";
/// `embodiment`: Embodiment name.
pub const EMBODIMENT: &str = "embodiment";
/// `start_frame`: Anchor frame in the episode.
pub const START_FRAME: &str = "start_frame";
/// `start_time`: Anchor time (s).
pub const START_TIME: &str = "start_time";
/// `segment_frames`: Frames of the segment.
pub const SEGMENT_FRAMES: &str = "segment_frames";
/// `fps`: Dataset rate (Hz).
pub const FPS: &str = "fps";
/// `num_joints`: Joint tokens D_a.
pub const NUM_JOINTS: &str = "num_joints";
/// `actions`: Action chunk per joint (T values).
pub const ACTIONS: &str = "actions";
/// `action_mask`: Real (not padded) action steps.
pub const ACTION_MASK: &str = "action_mask";
/// `state`: Observed joint positions per joint (T_o values).
pub const STATE: &str = "state";
/// `joint_index`: Joint index in the embodiment.
pub const JOINT_INDEX: &str = "joint_index";
/// `joint_embodiment`: Joint embodiment id.
pub const JOINT_EMBODIMENT: &str = "joint_embodiment";
/// `joint_function`: Joint functional category id.
pub const JOINT_FUNCTION: &str = "joint_function";
/// `joint_rotation`: Joint rotation axis id.
pub const JOINT_ROTATION: &str = "joint_rotation";
/// `joint_side`: Joint side code.
pub const JOINT_SIDE: &str = "joint_side";
/// `point_counts`: Points per cloud frame.
pub const POINT_COUNTS: &str = "point_counts";
/// `points`: Point clouds (float32 xyz bytes).
pub const POINTS: &str = "points";
/// `colors`: Point colours (uint8 rgb bytes).
pub const COLORS: &str = "colors";
/// `instruction`: Language instruction.
pub const INSTRUCTION: &str = "instruction";

/// Every column, in schema order.
pub const ALL: [&str; 23] = [
    SAMPLE_ID,
    EPISODE_ID,
    SOURCE,
    DOMAIN,
    EMBODIMENT_ID,
    EMBODIMENT,
    START_FRAME,
    START_TIME,
    SEGMENT_FRAMES,
    FPS,
    NUM_JOINTS,
    ACTIONS,
    ACTION_MASK,
    STATE,
    JOINT_INDEX,
    JOINT_EMBODIMENT,
    JOINT_FUNCTION,
    JOINT_ROTATION,
    JOINT_SIDE,
    POINT_COUNTS,
    POINTS,
    COLORS,
    INSTRUCTION,
];

#[cfg(test)]
mod tests {
    #[test]
    fn constants_are_the_schema_fields_in_order() {
        let def = super::super::schema::SchemaDef::builtin();
        let names: Vec<&str> = def.fields.iter().map(|f| f.name.as_str()).collect();
        assert_eq!(names, super::ALL);
    }
}
