//! Training: TD3 / MATD3 on burn (flex CPU backend), replay, the HDRL loop, export.
pub mod nets;
pub mod replay;
pub mod td3;
pub mod beam_reward;
pub mod pendulum;
pub mod hdrl;
pub mod teacher;
pub mod head_label;
pub mod export;
