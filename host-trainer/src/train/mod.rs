//! Training: TD3 / MATD3 on burn (flex CPU backend), replay, the HDRL loop, export.
pub mod beam_reward;
pub mod export;
pub mod hdrl;
pub mod head_label;
pub mod layout;
pub mod nets;
pub mod pendulum;
pub mod replay;
pub mod td3;
pub mod teacher;
