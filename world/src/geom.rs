//! Cells, the 8 headings and the 5 relative actions (spec/algorithms.md §3.1).

use serde::{Deserialize, Serialize};

/// A grid cell. `x` grows to the right, `y` grows **downwards** (spec §3.1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Cell {
    pub x: i32,
    pub y: i32,
}

impl Cell {
    pub const fn new(x: i32, y: i32) -> Self {
        Cell { x, y }
    }

    /// The cell `k` steps away along `h`.
    pub fn step(self, h: Heading, k: i32) -> Cell {
        let (dx, dy) = h.delta();
        Cell::new(self.x + k * dx, self.y + k * dy)
    }

    /// Chebyshev distance max(|dx|, |dy|), the range of spec §3.2.
    pub fn chebyshev(self, other: Cell) -> i32 {
        (self.x - other.x).abs().max((self.y - other.y).abs())
    }
}

/// One of the 8 absolute headings, clockwise from north: 0 N, 1 NE, 2 E, 3 SE, 4 S, 5 SW, 6 W, 7 NW.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Heading(u8);

/// `(dx, dy)` of each heading, indexed by the heading number (spec §3.1 table).
const DELTAS: [(i32, i32); 8] = [
    (0, -1),
    (1, -1),
    (1, 0),
    (1, 1),
    (0, 1),
    (-1, 1),
    (-1, 0),
    (-1, -1),
];

impl Heading {
    pub const N: Heading = Heading(0);
    pub const NE: Heading = Heading(1);
    pub const E: Heading = Heading(2);
    pub const SE: Heading = Heading(3);
    pub const S: Heading = Heading(4);
    pub const SW: Heading = Heading(5);
    pub const W: Heading = Heading(6);
    pub const NW: Heading = Heading(7);

    /// The heading with number `n mod 8`.
    pub const fn new(n: u8) -> Heading {
        Heading(n % 8)
    }

    pub const fn index(self) -> u8 {
        self.0
    }

    pub const fn delta(self) -> (i32, i32) {
        DELTAS[self.0 as usize]
    }

    /// Turn by `d` eighths of a circle (negative = counter-clockwise).
    pub fn turn(self, d: i32) -> Heading {
        Heading((self.0 as i32 + d).rem_euclid(8) as u8)
    }

    /// The sign-based absolute bearing from `from` to `to` (spec §3.2: 8 sectors by the signs
    /// of dx and dy, not by angle). `None` when the cells coincide.
    pub fn bearing(from: Cell, to: Cell) -> Option<Heading> {
        let sx = (to.x - from.x).signum();
        let sy = (to.y - from.y).signum();
        DELTAS
            .iter()
            .position(|&d| d == (sx, sy))
            .map(|i| Heading(i as u8))
    }

    /// The initial heading of a trial (spec §3.1): the target bearing with NE/NW made N and
    /// SE/SW made S; N, E, S, W stay.
    pub fn adjusted(self) -> Heading {
        match self.0 {
            1 | 7 => Heading::N,
            3 | 5 => Heading::S,
            _ => self,
        }
    }

    /// The bearing of `target` relative to this heading: 0 ahead, 1 ahead-right, 2 right, …,
    /// 7 ahead-left, i.e. `(8 + b_t − h) mod 8` (spec §3.2, §11).
    pub fn relative(self, target: Heading) -> u8 {
        (8 + target.0 - self.0) % 8
    }
}

/// The number of relative actions.
pub const ACTIONS: usize = 5;

/// A relative action a ∈ {0..4}: turn by d = a − 2 eighths (LEFT −90°, LEFT-FRONT −45°, FRONT,
/// RIGHT-FRONT, RIGHT), then move one cell along the new heading (spec §3.1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Action(u8);

impl Action {
    pub const LEFT: Action = Action(0);
    pub const LEFT_FRONT: Action = Action(1);
    pub const FRONT: Action = Action(2);
    pub const RIGHT_FRONT: Action = Action(3);
    pub const RIGHT: Action = Action(4);

    /// `None` unless `a < 5`.
    pub fn new(a: u8) -> Option<Action> {
        (a < ACTIONS as u8).then_some(Action(a))
    }

    pub const fn index(self) -> usize {
        self.0 as usize
    }

    /// All five actions in index order.
    pub fn all() -> impl Iterator<Item = Action> {
        (0..ACTIONS as u8).map(Action)
    }

    /// The heading after turning from `h`.
    pub fn heading_after(self, h: Heading) -> Heading {
        h.turn(self.0 as i32 - 2)
    }

    /// Where an agent at `cell` facing `h` ends up, and its new heading.
    pub fn apply(self, cell: Cell, h: Heading) -> (Cell, Heading) {
        let nh = self.heading_after(h);
        (cell.step(nh, 1), nh)
    }
}

/// A set of actions as a 5-bit mask (bit a set = action a is in the set).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct ActionSet(u8);

impl ActionSet {
    pub const EMPTY: ActionSet = ActionSet(0);
    pub const ALL: ActionSet = ActionSet(0b1_1111);

    /// Build from the raw mask; bits above the fifth are dropped.
    pub const fn from_bits(bits: u8) -> ActionSet {
        ActionSet(bits & 0b1_1111)
    }

    pub const fn bits(self) -> u8 {
        self.0
    }

    pub fn contains(self, a: Action) -> bool {
        self.0 & (1 << a.0) != 0
    }

    pub fn insert(&mut self, a: Action) {
        self.0 |= 1 << a.0;
    }

    pub fn remove(&mut self, a: Action) {
        self.0 &= !(1 << a.0);
    }

    pub fn is_empty(self) -> bool {
        self.0 == 0
    }

    pub fn len(self) -> usize {
        self.0.count_ones() as usize
    }

    /// The members in index order.
    pub fn iter(self) -> impl Iterator<Item = Action> {
        Action::all().filter(move |a| self.contains(*a))
    }

    /// The `k`-th member in index order.
    pub fn nth(self, k: usize) -> Option<Action> {
        self.iter().nth(k)
    }
}

impl FromIterator<Action> for ActionSet {
    fn from_iter<I: IntoIterator<Item = Action>>(iter: I) -> Self {
        let mut s = ActionSet::EMPTY;
        for a in iter {
            s.insert(a);
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bearing_is_sign_based() {
        let o = Cell::new(5, 5);
        assert_eq!(Heading::bearing(o, Cell::new(5, 0)), Some(Heading::N));
        assert_eq!(Heading::bearing(o, Cell::new(15, 4)), Some(Heading::NE));
        assert_eq!(Heading::bearing(o, Cell::new(6, 15)), Some(Heading::SE));
        assert_eq!(Heading::bearing(o, Cell::new(0, 5)), Some(Heading::W));
        assert_eq!(Heading::bearing(o, o), None);
    }

    #[test]
    fn relative_bearing_vectors_of_spec_11() {
        // heading N, target due E: index 2 (right)
        assert_eq!(Heading::N.relative(Heading::E), 2);
        // heading E, target up-right (absolute NE): (8 + 1 − 2) mod 8 = 7 (ahead-left)
        assert_eq!(Heading::E.relative(Heading::NE), 7);
        assert_eq!(Heading::S.relative(Heading::S), 0);
        assert_eq!(Heading::S.relative(Heading::N), 4);
    }

    #[test]
    fn adjusted_initial_heading() {
        assert_eq!(Heading::NE.adjusted(), Heading::N);
        assert_eq!(Heading::NW.adjusted(), Heading::N);
        assert_eq!(Heading::SE.adjusted(), Heading::S);
        assert_eq!(Heading::SW.adjusted(), Heading::S);
        assert_eq!(Heading::E.adjusted(), Heading::E);
        assert_eq!(Heading::W.adjusted(), Heading::W);
    }

    #[test]
    fn actions_turn_then_move() {
        let c = Cell::new(3, 3);
        assert_eq!(
            Action::FRONT.apply(c, Heading::N),
            (Cell::new(3, 2), Heading::N)
        );
        assert_eq!(
            Action::LEFT.apply(c, Heading::N),
            (Cell::new(2, 3), Heading::W)
        );
        assert_eq!(
            Action::RIGHT_FRONT.apply(c, Heading::N),
            (Cell::new(4, 2), Heading::NE)
        );
        assert_eq!(
            Action::LEFT_FRONT.apply(c, Heading::N),
            (Cell::new(2, 2), Heading::NW)
        );
        assert_eq!(
            Action::RIGHT.apply(c, Heading::W),
            (Cell::new(3, 2), Heading::N)
        );
    }

    #[test]
    fn action_set_basics() {
        let s: ActionSet = [Action::LEFT, Action::RIGHT].into_iter().collect();
        assert_eq!(s.len(), 2);
        assert_eq!(s.nth(1), Some(Action::RIGHT));
        assert!(!s.contains(Action::FRONT));
        assert_eq!(ActionSet::from_bits(0xff), ActionSet::ALL);
        assert_eq!(Action::new(5), None);
    }
}
