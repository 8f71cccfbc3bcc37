//! Where each process of a run runs, and so which services cross each domain's border and
//! whose frames each bridge brings in (DESIGN.md's process model).

use std::collections::BTreeSet;

use memas_bus::messages::WORLD;
use memas_bus::topic::Topic;

/// Where each process of a run runs: a domain index for the world and for every agent
/// (navigators first). Inspectors (`memas ps`, `top`) run beside the world.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Placement {
    pub world: usize,
    pub agents: Vec<usize>,
    pub navigators: usize,
}

/// The services a domain's bridge relays.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Crossing {
    /// Published in this domain, read in another.
    pub out: Vec<Topic>,
    /// Published in another domain, read in this one.
    pub into: Vec<Topic>,
}

impl Placement {
    /// Every process in one domain: a run of one host.
    pub fn one_domain(agents: usize, navigators: usize) -> Placement {
        Placement {
            world: 0,
            agents: vec![0; agents],
            navigators,
        }
    }

    pub fn domains(&self) -> usize {
        1 + self
            .agents
            .iter()
            .copied()
            .chain([self.world])
            .max()
            .unwrap_or(0)
    }

    /// The senders (agent indices, or [`WORLD`]) that publish on `t`, and the domains of its
    /// readers (DESIGN.md's process model; the topics' own comments in [`Topic`]).
    fn ends(&self, t: Topic) -> (Vec<u32>, BTreeSet<usize>) {
        let n = self.agents.len() as u32;
        let nav = self.navigators.min(self.agents.len()) as u32;
        let domain = |i: u32| self.agents.get(i as usize).copied();
        let navigator = |i: u32| (i < nav).then(|| domain(i)).flatten();
        let (publishers, readers): (Vec<u32>, Vec<usize>) = match t {
            Topic::Obs(i) => (vec![WORLD], domain(i).into_iter().collect()),
            Topic::Act(i) => (vec![i], vec![self.world]),
            Topic::DemoReq(i) | Topic::Demo(i) => {
                ((0..nav).collect(), navigator(i).into_iter().collect())
            }
            Topic::Status(i) => (vec![i], vec![self.world]),
            Topic::WorldStatus => (vec![WORLD], vec![self.world]),
            Topic::Reports => (
                (0..n).collect(),
                (0..nav).filter_map(domain).chain([self.world]).collect(),
            ),
            Topic::Control => (vec![WORLD], (0..n).filter_map(domain).collect()),
            Topic::Ptl => ((0..nav).collect(), (0..nav).filter_map(domain).collect()),
        };
        (publishers, readers.into_iter().collect())
    }

    /// The domain of a frame's sender (an agent index, or [`WORLD`]); `None` for no process of
    /// the run.
    fn domain_of(&self, sender: u32) -> Option<usize> {
        if sender == WORLD {
            return Some(self.world);
        }
        self.agents.get(sender as usize).copied()
    }

    /// The senders of `t` outside `domain`, whose frames its bridge brings in.
    pub fn far_senders(&self, t: Topic, domain: usize) -> Vec<u32> {
        let (publishers, _) = self.ends(t);
        publishers
            .into_iter()
            .filter(|&p| self.domain_of(p).is_some_and(|d| d != domain))
            .collect()
    }

    /// What the bridge of `domain` relays, each in [`Topic::all`]'s order.
    pub fn crossing(&self, domain: usize) -> Crossing {
        let mut c = Crossing::default();
        for t in Topic::all(self.agents.len()) {
            let (publishers, readers) = self.ends(t);
            let here = publishers.iter().any(|&p| self.sender_in(p, domain));
            if here && readers.iter().any(|&d| d != domain) {
                c.out.push(t);
            }
            if readers.contains(&domain) && !self.far_senders(t, domain).is_empty() {
                c.into.push(t);
            }
        }
        c
    }

    /// Is the sender of a frame's header (an agent index, or [`WORLD`]) in `domain`?
    pub(super) fn sender_in(&self, sender: u32, domain: usize) -> bool {
        self.domain_of(sender) == Some(domain)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_domain_crosses_nothing() {
        let p = Placement::one_domain(6, 3);
        assert_eq!(p.crossing(0), Crossing::default());
        assert_eq!(p.domains(), 1);
    }

    #[test]
    fn predators_apart_cross_their_own_services_and_the_shared_ones() {
        // the world and three navigators in domain 0, three predators in domain 1
        let p = Placement {
            world: 0,
            agents: vec![0, 0, 0, 1, 1, 1],
            navigators: 3,
        };
        let a = p.crossing(0);
        let b = p.crossing(1);
        for i in 3..6 {
            assert!(a.out.contains(&Topic::Obs(i)) && b.into.contains(&Topic::Obs(i)));
            assert!(b.out.contains(&Topic::Act(i)) && a.into.contains(&Topic::Act(i)));
            assert!(b.out.contains(&Topic::Status(i)));
        }
        for i in 3..6 {
            assert!(
                !a.out.contains(&Topic::Demo(i)),
                "a predator takes no demonstration"
            );
            assert!(!a.out.contains(&Topic::DemoReq(i)));
        }
        for i in 0..3 {
            assert!(
                !a.out.contains(&Topic::Obs(i)),
                "a navigator's own stay home"
            );
            assert!(!a.out.contains(&Topic::Demo(i)) && !b.into.contains(&Topic::Demo(i)));
        }
        assert!(a.out.contains(&Topic::Control) && b.into.contains(&Topic::Control));
        // predators report to the world and the navigators; nobody in domain 1 reads reports
        assert!(b.out.contains(&Topic::Reports) && a.into.contains(&Topic::Reports));
        assert!(!a.out.contains(&Topic::Reports));
        assert!(!a.out.contains(&Topic::Ptl) && !b.out.contains(&Topic::Ptl));
    }

    #[test]
    fn a_frame_goes_out_only_from_its_senders_domain() {
        let p = Placement {
            world: 0,
            agents: vec![0, 1],
            navigators: 2,
        };
        assert!(p.sender_in(WORLD, 0) && !p.sender_in(WORLD, 1));
        assert!(p.sender_in(1, 1) && !p.sender_in(1, 0));
        assert!(!p.sender_in(7, 0) && !p.sender_in(7, 1), "no such agent");
    }

    #[test]
    fn each_far_sender_of_a_service_gets_a_publisher_of_its_own() {
        // navigators 0 and 1 in domain 0 with the world, navigator 2 and two predators in 1
        let p = Placement {
            world: 0,
            agents: vec![0, 0, 1, 1, 1],
            navigators: 3,
        };
        assert_eq!(p.far_senders(Topic::Reports, 0), vec![2, 3, 4]);
        assert_eq!(p.far_senders(Topic::Reports, 1), vec![0, 1]);
        assert_eq!(p.far_senders(Topic::DemoReq(2), 1), vec![0, 1]);
        assert_eq!(p.far_senders(Topic::Obs(3), 1), vec![WORLD]);
        assert_eq!(p.far_senders(Topic::Act(3), 0), vec![3]);
        assert!(p.far_senders(Topic::Act(0), 0).is_empty());
    }
}
