//! The orchestrator's clock over one episode, written once for the simulator and the
//! supervisor: the episode's settings and its reset tick, then a step tick per step and the
//! final tick, each acknowledged by the logger or lost, until the logger says the episode is
//! over. Too many lost ticks in a row end it: nothing gets through.

use crate::node::NodeError;
use it2track_types::graph::Sample;
use it2track_types::messages::{EpisodeReset, Tick, TickDone, TickKind};

/// Consecutive ticks without an acknowledgement after which a lockstep episode stops.
pub const MAX_CONSECUTIVE_LOST: u64 = 100;

/// What the clock does after a tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Progress {
    /// On to the next tick.
    Next,
    /// The logger ended the episode.
    Over,
}

#[derive(Debug, Clone)]
pub struct EpisodeClock {
    episode: u64,
    steps: u64,
    lost_in_a_row: u64,
}

impl EpisodeClock {
    /// Episode `reset.episode` of `steps` steps.
    pub fn new(reset: &EpisodeReset, steps: u64) -> Self {
        EpisodeClock {
            episode: reset.episode,
            steps,
            lost_in_a_row: 0,
        }
    }

    pub fn episode(&self) -> u64 {
        self.episode
    }

    /// What opens the episode, in order: its settings, then its reset tick.
    pub fn opening(&self, reset: EpisodeReset) -> [Sample; 2] {
        [
            Sample::Episode(Box::new(reset)),
            Sample::Tick(Tick::new(self.episode, 0, TickKind::Reset)),
        ]
    }

    /// The ticks' numbers, the final one last.
    pub fn ticks(&self) -> std::ops::RangeInclusive<u64> {
        0..=self.steps
    }

    /// Tick `k`: a step, or the final tick.
    pub fn tick(&self, k: u64) -> Tick {
        let kind = if k == self.steps {
            TickKind::Final
        } else {
            TickKind::Step
        };
        Tick::new(self.episode, k, kind)
    }

    /// Whether `done` completes tick `k`: it acknowledges it, or ends the episode.
    #[inline]
    pub fn completes(&self, done: &TickDone, k: u64) -> bool {
        done.episode == self.episode && (done.tick == k || done.episode_over == 1)
    }

    /// Notes how tick `k` ended: completed by `done`, or lost (not counted while `excused`,
    /// as when a service is away and the ticks meanwhile are lost by design).
    pub fn settle(
        &mut self,
        k: u64,
        done: Option<&TickDone>,
        excused: bool,
    ) -> Result<Progress, NodeError> {
        match done {
            Some(d) if d.episode_over == 1 => return Ok(Progress::Over),
            Some(_) => self.lost_in_a_row = 0,
            None if excused => {}
            None => {
                self.lost_in_a_row += 1;
                if self.lost_in_a_row >= MAX_CONSECUTIVE_LOST {
                    return Err(NodeError::NothingGetsThrough {
                        from: k + 1 - self.lost_in_a_row,
                        to: k,
                    });
                }
            }
        }
        Ok(Progress::Next)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn done(tick: u64, over: bool) -> TickDone {
        TickDone {
            episode: 7,
            tick,
            episode_over: over as u32,
            ..TickDone::default()
        }
    }

    #[test]
    fn the_last_tick_is_final_and_the_opening_is_the_reset_then_its_tick() {
        let reset = EpisodeReset {
            episode: 7,
            ..EpisodeReset::default()
        };
        let clock = EpisodeClock::new(&reset, 3);
        let kinds: Vec<u32> = clock.ticks().map(|k| clock.tick(k).kind).collect();
        let (step, last) = (TickKind::Step as u32, TickKind::Final as u32);
        assert_eq!(kinds, [step, step, step, last]);
        match clock.opening(reset) {
            [Sample::Episode(r), Sample::Tick(t)] => {
                assert_eq!(r.episode, 7);
                assert_eq!((t.episode, t.tick, t.kind), (7, 0, TickKind::Reset as u32));
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn a_tick_is_completed_by_its_own_acknowledgement_or_the_episodes_end() {
        let clock = EpisodeClock::new(
            &EpisodeReset {
                episode: 7,
                ..EpisodeReset::default()
            },
            10,
        );
        assert!(clock.completes(&done(4, false), 4));
        assert!(!clock.completes(&done(3, false), 4));
        assert!(clock.completes(&done(2, true), 4));
        let other_episode = TickDone {
            episode: 6,
            ..done(4, false)
        };
        assert!(!clock.completes(&other_episode, 4));
    }

    #[test]
    fn lost_ticks_in_a_row_end_the_episode_unless_excused_or_broken_by_an_acknowledgement() {
        let mut clock = EpisodeClock::new(&EpisodeReset::default(), 1000);
        for k in 0..MAX_CONSECUTIVE_LOST - 1 {
            assert_eq!(clock.settle(k, None, false).unwrap(), Progress::Next);
        }
        let k = MAX_CONSECUTIVE_LOST - 1;
        assert_eq!(clock.settle(k, None, true).unwrap(), Progress::Next);
        assert_eq!(
            clock.settle(k, Some(&done(k, false)), false).unwrap(),
            Progress::Next
        );
        for k in 0..MAX_CONSECUTIVE_LOST - 1 {
            clock.settle(k, None, false).unwrap();
        }
        match clock.settle(500, None, false) {
            Err(NodeError::NothingGetsThrough { from, to }) => {
                assert_eq!((from, to), (500 + 1 - MAX_CONSECUTIVE_LOST, 500))
            }
            other => panic!("{other:?}"),
        }
        assert_eq!(
            clock.settle(0, Some(&done(0, true)), false).unwrap(),
            Progress::Over
        );
    }
}
