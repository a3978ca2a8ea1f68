//! The last few messages of an input, by tick, for a realtime stage that pairs inputs of one tick arriving
//! apart: when the stages before it took longer than a tick, the newest state and scene are already those
//! of the next tick by the time a tick's warm start (or batch) comes, and a stage holding only the newest
//! would never find a matching pair. A late plan is still what the plant's degraded commands use (the
//! newest plan's input for the tick), so pairing by tick keeps a slow chain planning instead of starving it.
//! In lockstep only one tick is in flight: the newest is the one paired, as before.

use std::collections::VecDeque;

use msg::Payload;

/// Ticks kept: a chain more than this many ticks behind gives up the tick.
pub(crate) const RECENT_TICKS: usize = 8;

/// Copies of the last [`RECENT_TICKS`] messages, oldest first.
pub(crate) struct Recent<T: Payload> {
    items: VecDeque<T>,
}

impl<T: Payload> Recent<T> {
    pub fn new() -> Self {
        Self {
            items: VecDeque::with_capacity(RECENT_TICKS),
        }
    }

    /// Keep `message` (a tick seen again replaces the one kept: a restarted writer sends it again).
    pub fn push(&mut self, message: &T) {
        let tick = message.header().tick;
        if let Some(kept) = self.items.iter_mut().find(|m| m.header().tick == tick) {
            *kept = *message;
            return;
        }
        if self.items.len() == RECENT_TICKS {
            self.items.pop_front();
        }
        // in tick order: a late message goes before the newer ones
        let at = self
            .items
            .iter()
            .position(|m| m.header().tick > tick)
            .unwrap_or(self.items.len());
        self.items.insert(at, *message);
    }

    /// The message of `tick`, if kept.
    pub fn get(&self, tick: u64) -> Option<&T> {
        self.items.iter().find(|m| m.header().tick == tick)
    }

    /// The oldest tick kept.
    pub fn oldest(&self) -> Option<u64> {
        self.items.front().map(|m| m.header().tick)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use msg::PlantStateMsg;

    fn at(tick: u64, vx: f64) -> PlantStateMsg {
        let mut m = PlantStateMsg::zeroed();
        m.header.tick = tick;
        m.state[4] = vx;
        m
    }

    #[test]
    fn keeps_the_last_ticks_in_order_and_finds_them_by_tick() {
        let mut recent = Recent::new();
        for t in 0..10 {
            recent.push(&at(t, t as f64));
        }
        assert_eq!(recent.oldest(), Some(2));
        assert_eq!(recent.get(9).map(|m| m.state[4]), Some(9.0));
        assert!(recent.get(1).is_none());
        recent.push(&at(9, 0.5));
        assert_eq!(recent.get(9).map(|m| m.state[4]), Some(0.5));
    }
}
