//! Frame stacking (SB3's `VecFrameStack`, Gymnasium's `FrameStackObservation`): a policy that
//! observes the last `k` observations of its environment, newest first, so that what one
//! observation leaves out but its change over a step shows (a vehicle's acceleration, hence its
//! attitude, from two velocities) is there to read. At the start of an episode the first
//! observation fills every slot.
//!
//! [`ObservationHistory`] is the buffer, for whoever feeds a policy step by step (the tracker's
//! serving path, a labelling loop); [`FrameStack`] wraps an [`Env`] with it, for training.

use crate::env::{Env, EnvError, EnvSpec, Step, check_len};

/// The last `k` observations of `dim` numbers each, newest first.
#[derive(Debug, Clone, PartialEq)]
pub struct ObservationHistory {
    dim: usize,
    frames: usize,
    /// `frames × dim` numbers, the newest observation first; empty until the first push.
    stacked: Vec<f32>,
}

impl ObservationHistory {
    /// An empty history of `frames` (at least 1) observations of `dim` numbers.
    pub fn new(dim: usize, frames: usize) -> Self {
        Self {
            dim,
            frames: frames.max(1),
            stacked: Vec::new(),
        }
    }

    /// Observations kept.
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// The length of [`Self::stacked`]: `frames × dim`.
    pub fn stacked_dim(&self) -> usize {
        self.frames * self.dim
    }

    /// Forgets every observation: the next push starts a new episode.
    pub fn clear(&mut self) {
        self.stacked.clear();
    }

    /// Adds the newest observation (`dim` numbers); the first after [`Self::clear`] fills every
    /// slot.
    pub fn push(&mut self, observation: &[f32]) -> Result<(), EnvError> {
        check_len("observation", self.dim, observation.len())?;
        if self.stacked.is_empty() {
            self.stacked = observation.repeat(self.frames);
        } else {
            let older = self.stacked.len() - self.dim;
            self.stacked.copy_within(..older, self.dim);
            self.stacked[..self.dim].copy_from_slice(observation);
        }
        Ok(())
    }

    /// The stacked observation, newest first (empty before the first push).
    pub fn stacked(&self) -> &[f32] {
        &self.stacked
    }
}

/// An environment whose observation is the last `frames` observations of `env`, newest first.
#[derive(Debug, Clone)]
pub struct FrameStack<E> {
    env: E,
    history: ObservationHistory,
    /// `env`'s own observation.
    frame: Vec<f32>,
}

impl<E: Env> FrameStack<E> {
    /// `env` observed over its last `frames` observations (1: `env` as it is).
    pub fn new(env: E, frames: usize) -> Self {
        let dim = env.spec().observation_dim;
        Self {
            env,
            history: ObservationHistory::new(dim, frames),
            frame: vec![0.0; dim],
        }
    }

    pub fn inner(&self) -> &E {
        &self.env
    }

    fn write(&self, observation: &mut [f32]) -> Result<(), EnvError> {
        check_len("observation", self.history.stacked_dim(), observation.len())?;
        observation.copy_from_slice(self.history.stacked());
        Ok(())
    }
}

impl<E: Env> Env for FrameStack<E> {
    fn spec(&self) -> EnvSpec {
        let spec = self.env.spec();
        EnvSpec {
            observation_dim: self.history.stacked_dim(),
            ..spec
        }
    }

    fn reset(&mut self, seed: Option<u64>, observation: &mut [f32]) -> Result<(), EnvError> {
        self.env.reset(seed, &mut self.frame)?;
        self.history.clear();
        self.history.push(&self.frame)?;
        self.write(observation)
    }

    fn step(&mut self, action: &[f32], observation: &mut [f32]) -> Result<Step, EnvError> {
        let step = self.env.step(action, &mut self.frame)?;
        self.history.push(&self.frame)?;
        self.write(observation)?;
        Ok(step)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Pendulum;

    #[test]
    fn the_history_is_newest_first_and_starts_full() {
        let mut h = ObservationHistory::new(2, 3);
        h.push(&[1.0, 2.0]).unwrap();
        assert_eq!(h.stacked(), &[1.0, 2.0, 1.0, 2.0, 1.0, 2.0]);
        h.push(&[3.0, 4.0]).unwrap();
        h.push(&[5.0, 6.0]).unwrap();
        h.push(&[7.0, 8.0]).unwrap();
        assert_eq!(h.stacked(), &[7.0, 8.0, 5.0, 6.0, 3.0, 4.0]);
        h.clear();
        h.push(&[9.0, 9.5]).unwrap();
        assert_eq!(h.stacked(), &[9.0, 9.5, 9.0, 9.5, 9.0, 9.5]);
        assert!(h.push(&[1.0]).is_err());
    }

    #[test]
    fn a_stacked_env_shows_the_inner_observations_in_order() {
        let mut plain = Pendulum::new(0);
        let mut stacked = FrameStack::new(Pendulum::new(0), 2);
        assert_eq!(stacked.spec().observation_dim, 6);
        let (mut o, mut s) = ([0.0; 3], [0.0; 6]);
        plain.reset(Some(5), &mut o).unwrap();
        stacked.reset(Some(5), &mut s).unwrap();
        assert_eq!(s, [o[0], o[1], o[2], o[0], o[1], o[2]]);
        let mut previous = o;
        for _ in 0..4 {
            let a = plain.step(&[0.7], &mut o).unwrap();
            let b = stacked.step(&[0.7], &mut s).unwrap();
            assert_eq!(a, b);
            assert_eq!(&s[..3], &o);
            assert_eq!(&s[3..], &previous);
            previous = o;
        }
    }
}
