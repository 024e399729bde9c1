//! The layer-2 and layer-1 learners' joint observations and actions: their widths, how the
//! environment's state becomes a joint observation, how a joint action becomes the
//! environment's action, and the agent groups over them. Shared by the training loop
//! (`hdrl`), the teacher and the labels.

use sixdma_core::beam_head::{BeamHead, HEAD_PARAMS, structured_beam_action};
use sixdma_core::env::{Env, Layer2Action};
use sixdma_core::scenario::*;

use super::td3::{GroupSpec, MultiTd3};

/// Joint layer-2 observation on the default layout: the M UAV observations, then the beam
/// observation ([`l2_obs`] for either layout).
pub const L2_OBS: usize = UAVS * OBS_UAV + OBS_BEAM;

/// Width of the joint layer-2 observation when o_m has `layout`.
pub fn l2_obs(layout: UavLayout) -> usize {
    // Layout 5 puts the beam actor's correlation features where o_beam is, and o_beam itself
    // after them (the structured head's closed form and the labels need the CSI rows).
    UAVS * layout.obs_dim() + OBS_BEAM + if layout == UavLayout::Correlation { OBS_BEAM } else { 0 }
}

/// Joint layer-2 action: the M UAV actions, then the beam action.
pub const L2_ACT: usize = UAVS * ACT_UAV + ACT_BEAM;
/// Layer-2 agents: M UAVs and the beamformer.
pub const L2_AGENTS: usize = UAVS + 1;

/// Width of the layer-2 learners' joint action under `head`.
pub fn l2_act(head: BeamHead) -> usize {
    UAVS * ACT_UAV + head.outputs()
}

/// The head of a layer-2 learner, from its joint action width.
pub fn head_of(layer2: &MultiTd3) -> BeamHead {
    if layer2.act_dim == L2_ACT { BeamHead::Direct } else { BeamHead::Structured }
}

/// The layer-2 agent groups: the UAV actors (one ensemble), then the beam actor.
pub fn layer2_groups(head: BeamHead, layout: UavLayout) -> Vec<GroupSpec> {
    let o = layout.obs_dim();
    vec![
        GroupSpec { members: UAVS, obs_offset: 0, obs_dim: o, act_offset: 0, act_dim: ACT_UAV, actor_hidden: Some(UAV_ACTOR_HIDDEN) },
        GroupSpec {
            members: 1,
            obs_offset: UAVS * o,
            obs_dim: OBS_BEAM,
            act_offset: UAVS * ACT_UAV,
            act_dim: head.outputs(),
            actor_hidden: None,
        },
    ]
}

pub fn layer1_groups() -> Vec<GroupSpec> {
    vec![GroupSpec { members: 1, obs_offset: 0, obs_dim: OBS_SIXDMA, act_offset: 0, act_dim: ACT_SIXDMA, actor_hidden: None }]
}

/// Index of the beam agent's group in [`layer2_groups`].
pub const BEAM_GROUP: usize = 1;

/// With `--beam-gradient reward`, the beam actor ascends r_beam itself (a direct head only:
/// the reward model is a function of the beams, not of the structured head's parameters).
/// Joint layer-2 observation of the environment's current state, with o_m on `layout`
/// (the controller's: `sixdma_core::slot::uav_observation_with_neighbours` for the neighbours).
pub fn joint_obs(env: &Env, layout: UavLayout) -> Vec<f32> {
    let mut obs = env.observe();
    if layout == UavLayout::Station {
        sixdma_core::slot::write_layout_4(env.scenario(), &mut obs);
    }
    let mut s = Vec::with_capacity(l2_obs(layout));
    match layout {
        UavLayout::Plain | UavLayout::Station | UavLayout::Correlation => s.extend_from_slice(obs.uav.as_flattened()),
        UavLayout::Neighbours => {
            for m in 0..UAVS {
                s.extend_from_slice(&sixdma_core::slot::uav_observation_with_neighbours(&obs, m).expect("m < M"));
            }
        }
    }
    if layout == UavLayout::Correlation {
        s.extend_from_slice(&sixdma_core::beam_head::correlation_features(&obs.beam));
    }
    s.extend_from_slice(&obs.beam);
    s
}

/// The beam agent's part of a joint layer-2 observation (its last [`OBS_BEAM`] entries,
/// whichever the UAV layout).
pub fn beam_observation(obs: &[f32]) -> [f32; OBS_BEAM] {
    let mut beam = [0.0f32; OBS_BEAM];
    beam.copy_from_slice(&obs[obs.len() - OBS_BEAM..]);
    beam
}

/// A joint layer-2 action (the M UAV actions, then the beam action, or the structured head's
/// parameters, which become beams on the CSI of the joint observation `obs`, as the controller
/// makes them) as the environment's action type.
pub fn layer2_action(joint: &[f32], obs: &[f32]) -> Layer2Action {
    let mut action = Layer2Action { uav: [[0.0; ACT_UAV]; UAVS], beam: [0.0; ACT_BEAM] };
    action.uav.as_flattened_mut().copy_from_slice(&joint[..UAVS * ACT_UAV]);
    let beam = &joint[UAVS * ACT_UAV..];
    if beam.len() == HEAD_PARAMS {
        let mut params = [0.0f32; HEAD_PARAMS];
        params.copy_from_slice(beam);
        action.beam = structured_beam_action(&params, &beam_observation(obs));
    } else {
        action.beam.copy_from_slice(&beam[..ACT_BEAM]);
    }
    action
}
