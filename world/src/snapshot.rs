//! The physical state of one mission at one instant — field, mines, flag and bodies — and the
//! pure rules that read it: the valid-action rule, sonar, bearing and the state vector
//! (spec/algorithms.md §3.1–3.2, §3.6). This is also the snapshot an agent receives for its
//! virtual moves (behaviour prediction, spec §5.2), so agents and world run the same rules.

use serde::{Deserialize, Serialize};

use crate::geom::{Action, ActionSet, Cell, Heading};

/// Which kind of agent a body is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Role {
    Navigator,
    Predator,
}

impl Role {
    pub fn name(self) -> &'static str {
        match self {
            Role::Navigator => "navigator",
            Role::Predator => "predator",
        }
    }
}

/// How a navigator's mission ended. The declaration order is the classification order of
/// spec §3.5 / issue 2: success → collision → capture → mine → timeout.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Outcome {
    Success,
    Collision,
    Captured,
    Mine,
    Timeout,
}

impl Outcome {
    pub const ALL: [Outcome; 5] = [
        Outcome::Success,
        Outcome::Collision,
        Outcome::Captured,
        Outcome::Mine,
        Outcome::Timeout,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Outcome::Success => "success",
            Outcome::Collision => "collision",
            Outcome::Captured => "captured",
            Outcome::Mine => "mine",
            Outcome::Timeout => "timeout",
        }
    }

    /// A stable code for logs and digests.
    pub fn code(self) -> u8 {
        self as u8 + 1
    }
}

/// One agent's body on the field.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Body {
    pub role: Role,
    pub cell: Cell,
    pub heading: Heading,
    /// `None` while the agent is active. Predators are never ended (spec §3.6).
    pub ended: Option<Outcome>,
}

impl Body {
    pub fn is_active(&self) -> bool {
        self.ended.is_none()
    }
}

/// What an agent's sonar sees as obstacles (spec §3.2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum SonarKind {
    /// Mines; the border ends the ray.
    Mines,
    /// Every other active agent ("AV sonar"); mines are transparent.
    Agents,
    /// Other active navigators only.
    Navigators,
    /// Other predators only.
    Predators,
}

/// The layout of the state vector: complement-coded 5-reading sonar groups in order, then the
/// one-hot relative target bearing over 8 (spec §1.1).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct StateLayout {
    pub sonars: Vec<SonarKind>,
}

/// Entries of one complement-coded sonar group.
pub const SONAR_GROUP_LEN: usize = 10;
/// Entries of the bearing one-hot.
pub const BEARING_LEN: usize = 8;

impl StateLayout {
    /// The classic MNT state: mine sonar + bearing, 18 entries, |x| = 6.
    pub fn classic() -> Self {
        StateLayout {
            sonars: vec![SonarKind::Mines],
        }
    }

    /// The classic multi-agent state with AV sonar: 28 entries.
    pub fn classic_with_av() -> Self {
        StateLayout {
            sonars: vec![SonarKind::Mines, SonarKind::Agents],
        }
    }

    /// The seed's adapted MNT state: mines, navigators, predators, bearing; 38 entries (§3.6).
    pub fn adapted() -> Self {
        StateLayout {
            sonars: vec![
                SonarKind::Mines,
                SonarKind::Navigators,
                SonarKind::Predators,
            ],
        }
    }

    /// Length of the state vector.
    pub fn len(&self) -> usize {
        self.sonars.len() * SONAR_GROUP_LEN + BEARING_LEN
    }

    pub fn is_empty(&self) -> bool {
        false
    }

    /// Number of raw (not complement-coded) inputs: 5 per sonar group + 8 bearing bits; the
    /// MLP's state input (spec §2.1).
    pub fn raw_len(&self) -> usize {
        self.sonars.len() * 5 + BEARING_LEN
    }

    /// Extract the raw inputs from a complement-coded state vector.
    pub fn raw_inputs(&self, state: &[f64], out: &mut Vec<f64>) {
        out.clear();
        for g in 0..self.sonars.len() {
            out.extend_from_slice(&state[g * SONAR_GROUP_LEN..g * SONAR_GROUP_LEN + 5]);
        }
        let b = self.sonars.len() * SONAR_GROUP_LEN;
        out.extend_from_slice(&state[b..b + BEARING_LEN]);
    }
}

/// One body's view at the start of its phase ([`Snapshot::phase_view`]).
#[derive(Debug, Clone, PartialEq)]
pub struct PhaseView {
    pub state: Vec<f64>,
    pub valid: ActionSet,
    pub cell: Cell,
    pub heading: Heading,
}

impl PhaseView {
    /// The cell action `a` leads to.
    pub fn destination(&self, a: Action) -> Cell {
        a.apply(self.cell, self.heading).0
    }
}

/// Field geometry: width × height cells, mines and the flag.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Field {
    pub width: i32,
    pub height: i32,
    /// Row-major mine map, `width * height` entries.
    pub mines: Vec<bool>,
    pub flag: Cell,
}

impl Field {
    pub fn inside(&self, c: Cell) -> bool {
        c.x >= 0 && c.y >= 0 && c.x < self.width && c.y < self.height
    }

    pub fn is_mine(&self, c: Cell) -> bool {
        self.inside(c) && self.mines[(c.y * self.width + c.x) as usize]
    }

    /// The cells holding mines, in row-major order.
    pub fn mine_cells(&self) -> impl Iterator<Item = Cell> + '_ {
        (0..self.height)
            .flat_map(move |y| (0..self.width).map(move |x| Cell::new(x, y)))
            .filter(|c| self.is_mine(*c))
    }
}

/// The whole physical state: the snapshot of spec §5.2.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Snapshot {
    pub field: Field,
    pub bodies: Vec<Body>,
}

impl Snapshot {
    /// The valid actions of an agent at `cell` facing `h`: those whose destination lies inside
    /// the field (spec §3.1).
    pub fn valid_actions_at(&self, cell: Cell, h: Heading) -> ActionSet {
        Action::all()
            .filter(|a| self.field.inside(a.apply(cell, h).0))
            .collect()
    }

    /// The valid actions of body `i`.
    pub fn valid_actions(&self, i: usize) -> ActionSet {
        let b = &self.bodies[i];
        self.valid_actions_at(b.cell, b.heading)
    }

    /// One sonar ray (spec §3.2): r counts cells from the agent's own cell that are inside the
    /// field and free; the reading is 1/r, or 0 when the agent's own cell is an obstacle.
    fn ray(&self, cell: Cell, dir: Heading, obstacle: impl Fn(Cell) -> bool) -> f64 {
        let mut r = 0;
        loop {
            let c = cell.step(dir, r);
            if !self.field.inside(c) || obstacle(c) {
                break;
            }
            r += 1;
        }
        if r == 0 {
            0.0
        } else {
            1.0 / r as f64
        }
    }

    /// One agent-sonar ray: [`Self::ray`] with the active bodies other than `me` (of `role`,
    /// or of any role) as obstacles, found from the bodies in one pass instead of cell by
    /// cell (the world senses every agent every step: O(bodies) per ray, not O(bodies × range)).
    fn agent_ray(&self, me: usize, cell: Cell, dir: Heading, role: Option<Role>) -> f64 {
        let (dx, dy) = dir.delta();
        // the first k at which the ray leaves the field
        let room = |p: i32, d: i32, size: i32| match d {
            1 => size - p,
            -1 => p + 1,
            _ => i32::MAX,
        };
        let mut r = if self.field.inside(cell) {
            room(cell.x, dx, self.field.width).min(room(cell.y, dy, self.field.height))
        } else {
            0
        };
        for (j, b) in self.bodies.iter().enumerate() {
            if j == me || !b.is_active() || role.is_some_and(|r| r != b.role) {
                continue;
            }
            let (ox, oy) = (b.cell.x - cell.x, b.cell.y - cell.y);
            let k = if dx != 0 { ox * dx } else { oy * dy };
            if k >= 0 && k < r && ox == k * dx && oy == k * dy {
                r = k;
            }
        }
        if r == 0 {
            0.0
        } else {
            1.0 / r as f64
        }
    }

    /// The five relative readings (left … right, i.e. headings h−2 … h+2) of one sonar kind for
    /// body `me` standing at `cell` facing `h` (spec §3.2).
    pub fn sonar(&self, me: usize, cell: Cell, h: Heading, kind: SonarKind) -> [f64; 5] {
        let mut out = [0.0; 5];
        for (k, o) in out.iter_mut().enumerate() {
            let dir = h.turn(k as i32 - 2);
            *o = match kind {
                SonarKind::Mines => self.ray(cell, dir, |c| self.field.is_mine(c)),
                SonarKind::Agents => self.agent_ray(me, cell, dir, None),
                SonarKind::Navigators => self.agent_ray(me, cell, dir, Some(Role::Navigator)),
                SonarKind::Predators => self.agent_ray(me, cell, dir, Some(Role::Predator)),
            };
        }
        out
    }

    /// The target of body `i`: the flag for a navigator; for a predator the nearest active
    /// navigator by Chebyshev distance, ties to the lowest index (spec §3.6, §10 #13).
    pub fn target_of(&self, i: usize) -> Option<Cell> {
        let b = &self.bodies[i];
        match b.role {
            Role::Navigator => Some(self.field.flag),
            Role::Predator => self
                .bodies
                .iter()
                .filter(|o| o.role == Role::Navigator && o.is_active())
                .min_by_key(|o| o.cell.chebyshev(b.cell))
                .map(|o| o.cell),
        }
    }

    /// The state vector of body `i` (spec §1.1), written into `out`.
    pub fn sense_into(&self, i: usize, layout: &StateLayout, out: &mut Vec<f64>) {
        let b = &self.bodies[i];
        self.sense_at_into(i, b.cell, b.heading, layout, out)
    }

    /// The state vector body `i` would have at `cell` facing `h`, other bodies unchanged.
    pub fn sense_at_into(
        &self,
        i: usize,
        cell: Cell,
        h: Heading,
        layout: &StateLayout,
        out: &mut Vec<f64>,
    ) {
        out.clear();
        for &kind in &layout.sonars {
            let s = self.sonar(i, cell, h, kind);
            out.extend_from_slice(&s);
            out.extend(s.iter().map(|v| 1.0 - v));
        }
        let mut bearing = [0.0; BEARING_LEN];
        if let Some(t) = self.target_of(i) {
            let rel = Heading::bearing(cell, t).map_or(0, |bt| h.relative(bt));
            bearing[rel as usize] = 1.0;
        } else {
            bearing[0] = 1.0;
        }
        out.extend_from_slice(&bearing);
    }

    /// The heading body `i` acts with in its next phase: turned 180° when it faces a dead end
    /// (spec §2, "dead end"; the same rule [`crate::Mission::begin_phase`] applies).
    pub fn phase_heading(&self, i: usize) -> Heading {
        let b = &self.bodies[i];
        if self.valid_actions_at(b.cell, b.heading).is_empty() {
            b.heading.turn(4)
        } else {
            b.heading
        }
    }

    /// What body `i` will see and may do at the start of its next phase: its state and valid
    /// actions after any dead-end turn, with the cell and heading its action applies to.
    /// Behaviour prediction (spec §5.2) reads an opponent through this, so the agents never
    /// restate the world's rules.
    pub fn phase_view(&self, i: usize, layout: &StateLayout) -> PhaseView {
        let h = self.phase_heading(i);
        let cell = self.bodies[i].cell;
        let mut state = Vec::with_capacity(layout.len());
        self.sense_at_into(i, cell, h, layout, &mut state);
        PhaseView {
            state,
            valid: self.valid_actions_at(cell, h),
            cell,
            heading: h,
        }
    }

    /// A copy with body `i` moved by action `a` (a virtual move, spec §5.2: the other bodies
    /// unchanged, no outcome applied).
    pub fn with_move(&self, i: usize, a: Action) -> Snapshot {
        let mut s = self.clone();
        let b = &mut s.bodies[i];
        let (c, h) = a.apply(b.cell, b.heading);
        b.cell = c;
        b.heading = h;
        s
    }

    /// Convenience: the state vector of body `i` as a new vector.
    pub fn sense(&self, i: usize, layout: &StateLayout) -> Vec<f64> {
        let mut v = Vec::with_capacity(layout.len());
        self.sense_into(i, layout, &mut v);
        v
    }

    /// The immediate reward of spec §3.3 (`EXP` variant) for a navigator at `cell`: 1/(1+d).
    pub fn proximity_reward(&self, cell: Cell) -> f64 {
        1.0 / (1.0 + cell.chebyshev(self.field.flag) as f64)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn empty_field(w: i32, h: i32) -> Field {
        Field {
            width: w,
            height: h,
            mines: vec![false; (w * h) as usize],
            flag: Cell::new(w - 1, h - 1),
        }
    }

    fn one_agent(field: Field, cell: Cell, h: Heading) -> Snapshot {
        Snapshot {
            field,
            bodies: vec![Body {
                role: Role::Navigator,
                cell,
                heading: h,
                ended: None,
            }],
        }
    }

    /// The agent sonar by its definition (spec §3.2): walk the ray cell by cell.
    fn agent_ray_by_cells(
        s: &Snapshot,
        me: usize,
        cell: Cell,
        dir: Heading,
        role: Option<Role>,
    ) -> f64 {
        let occupied = |c: Cell| {
            s.bodies.iter().enumerate().any(|(j, b)| {
                j != me && b.is_active() && b.cell == c && role.is_none_or(|r| r == b.role)
            })
        };
        s.ray(cell, dir, occupied)
    }

    #[test]
    fn agent_sonar_from_the_bodies_equals_walking_the_ray() {
        let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
        let mut next = |n: i32| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x % n as u64) as i32
        };
        for _ in 0..2000 {
            let (w, h) = (2 + next(14), 2 + next(14));
            let bodies = (0..1 + next(12))
                .map(|k| Body {
                    role: if k % 2 == 0 {
                        Role::Navigator
                    } else {
                        Role::Predator
                    },
                    cell: Cell::new(next(w), next(h)),
                    heading: Heading::N.turn(next(8)),
                    ended: (next(4) == 0).then_some(Outcome::Mine),
                })
                .collect();
            let s = Snapshot {
                field: empty_field(w, h),
                bodies,
            };
            let me = next(s.bodies.len() as i32) as usize;
            // the agent's own cell, or a virtual one (inside or just outside the field)
            let cell = if next(2) == 0 {
                s.bodies[me].cell
            } else {
                Cell::new(next(w + 2) - 1, next(h + 2) - 1)
            };
            for d in 0..8 {
                let dir = Heading::N.turn(d);
                for role in [None, Some(Role::Navigator), Some(Role::Predator)] {
                    assert_eq!(
                        s.agent_ray(me, cell, dir, role),
                        agent_ray_by_cells(&s, me, cell, dir, role),
                        "{s:?} me {me} at {cell:?} towards {dir:?} role {role:?}"
                    );
                }
            }
        }
    }

    #[test]
    fn sonar_vector_of_spec_11() {
        // 16 × 16, no mines, agent at (5, 0) heading N: (1/6, 1, 1, 1, 1/11).
        let s = one_agent(empty_field(16, 16), Cell::new(5, 0), Heading::N);
        let r = s.sonar(0, Cell::new(5, 0), Heading::N, SonarKind::Mines);
        assert_eq!(r, [1.0 / 6.0, 1.0, 1.0, 1.0, 1.0 / 11.0]);
    }

    #[test]
    fn mine_directly_ahead_reads_one() {
        let mut f = empty_field(16, 16);
        f.mines[(16 + 5) as usize] = true; // (5, 1)
        let s = one_agent(f, Cell::new(5, 0), Heading::S);
        let r = s.sonar(0, Cell::new(5, 0), Heading::S, SonarKind::Mines);
        assert_eq!(r[2], 1.0);
    }

    #[test]
    fn standing_on_a_mine_reads_zero() {
        let mut f = empty_field(8, 8);
        f.mines[(3 * 8 + 3) as usize] = true;
        let s = one_agent(f, Cell::new(3, 3), Heading::N);
        assert_eq!(
            s.sonar(0, Cell::new(3, 3), Heading::N, SonarKind::Mines),
            [0.0; 5]
        );
    }

    #[test]
    fn agent_sonar_separates_roles_and_ignores_mines() {
        let mut f = empty_field(10, 10);
        f.mines[(5 * 10 + 3) as usize] = true; // mine at (3, 5), between the two
        let mut s = one_agent(f, Cell::new(3, 7), Heading::N);
        s.bodies.push(Body {
            role: Role::Predator,
            cell: Cell::new(3, 3),
            heading: Heading::S,
            ended: None,
        });
        let pred = s.sonar(0, Cell::new(3, 7), Heading::N, SonarKind::Predators);
        let nav = s.sonar(0, Cell::new(3, 7), Heading::N, SonarKind::Navigators);
        assert_eq!(pred[2], 1.0 / 4.0); // mines are transparent
        assert_eq!(nav[2], 1.0 / 8.0); // border one beyond row 0
                                       // the predator sees the navigator 4 cells ahead
        let back = s.sonar(1, Cell::new(3, 3), Heading::S, SonarKind::Navigators);
        assert_eq!(back[2], 1.0 / 4.0);
        // an ended body is not an obstacle
        s.bodies[1].ended = Some(Outcome::Timeout);
        let pred = s.sonar(0, Cell::new(3, 7), Heading::N, SonarKind::Agents);
        assert_eq!(pred[2], 1.0 / 8.0);
    }

    #[test]
    fn state_vector_layout_and_norm() {
        let s = one_agent(empty_field(16, 16), Cell::new(5, 0), Heading::N);
        let v = s.sense(0, &StateLayout::classic());
        assert_eq!(v.len(), 18);
        let norm: f64 = v.iter().sum();
        assert!((norm - 6.0).abs() < 1e-12);
        // flag at (15, 15): SE of the agent, relative to N = 3 (behind-right)
        assert_eq!(v[10 + 3], 1.0);
        let a = s.sense(0, &StateLayout::adapted());
        assert_eq!(a.len(), 38);
        assert!((a.iter().sum::<f64>() - 16.0).abs() < 1e-12);
    }

    #[test]
    fn valid_actions_stay_inside() {
        let s = one_agent(empty_field(16, 16), Cell::new(0, 0), Heading::N);
        let v = s.valid_actions(0);
        assert_eq!(v.iter().collect::<Vec<_>>(), vec![Action::RIGHT]);
        let corner = one_agent(empty_field(16, 16), Cell::new(0, 0), Heading::NW);
        assert!(corner.valid_actions(0).is_empty());
    }

    #[test]
    fn predator_targets_nearest_navigator_lowest_index_on_ties() {
        let mut s = one_agent(empty_field(10, 10), Cell::new(0, 0), Heading::N);
        s.bodies.push(Body {
            role: Role::Navigator,
            cell: Cell::new(4, 4),
            heading: Heading::N,
            ended: None,
        });
        s.bodies.push(Body {
            role: Role::Predator,
            cell: Cell::new(2, 2),
            heading: Heading::N,
            ended: None,
        });
        assert_eq!(s.target_of(2), Some(Cell::new(0, 0)));
        s.bodies[0].ended = Some(Outcome::Mine);
        assert_eq!(s.target_of(2), Some(Cell::new(4, 4)));
    }
}
