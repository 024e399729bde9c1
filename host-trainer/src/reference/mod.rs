//! The non-learning references every learned number is judged against: the heuristic and
//! optimiser baselines ([`baselines`]), the planner behind the optimiser and the teacher
//! ([`planner`]), the optimisers on the active set ([`presence`]), the steering primitives they
//! share ([`steer`]) and the certified upper bound above them all ([`bound`]).
//!
//! Imports [`crate::slot`] and [`crate::scenario`]; never evaluation, learning or figures.

pub mod baselines;
pub mod bound;
pub mod planner;
pub mod presence;
pub mod steer;
