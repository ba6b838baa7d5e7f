//! Property tests of the protocol parser (issue 20: fuzzing for every parser): every shipped
//! protocol with random damage (bytes changed, lines dropped or repeated, text cut) is either a
//! protocol or refused with a located message that echoes no long word, never a panic. `PROPTEST_CASES` sets the
//! number of cases (default 256; `scripts/fuzz.sh` runs many more).

use proptest::prelude::*;
use sim_node::protocol::{Protocol, MAX_SHOWN_CHARS};

fn shipped() -> Vec<(String, String)> {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../recordings/protocols");
    let mut out: Vec<(String, String)> = std::fs::read_dir(&dir)
        .expect("recordings/protocols")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .map(|p| (p.display().to_string(), std::fs::read_to_string(&p).expect("a shipped protocol")))
        .collect();
    out.sort();
    assert!(out.len() >= 5, "shipped protocols: {}", out.len());
    out
}

#[derive(Clone, Debug)]
enum Damage {
    Byte { at: usize, to: char },
    DropLine(usize),
    RepeatLine(usize),
    Cut(usize),
}

fn damage() -> impl Strategy<Value = Damage> {
    let chars = prop_oneof![
        Just('='),
        Just('['),
        Just(']'),
        Just('"'),
        Just('\n'),
        Just('-'),
        Just('9'),
        Just('e'),
        Just('x'),
        Just('é'),
        Just('#')
    ];
    prop_oneof![
        (any::<usize>(), chars).prop_map(|(at, to)| Damage::Byte { at, to }),
        any::<usize>().prop_map(Damage::DropLine),
        any::<usize>().prop_map(Damage::RepeatLine),
        any::<usize>().prop_map(Damage::Cut),
    ]
}

fn apply(text: &str, d: &Damage) -> String {
    let lines: Vec<&str> = text.lines().collect();
    match *d {
        Damage::Byte { at, to } => {
            let chars: Vec<char> = text.chars().collect();
            let i = at % chars.len().max(1);
            chars.iter().enumerate().map(|(k, &c)| if k == i { to } else { c }).collect()
        }
        Damage::DropLine(k) => {
            let i = k % lines.len().max(1);
            lines.iter().enumerate().filter(|(j, _)| *j != i).map(|(_, l)| *l).collect::<Vec<_>>().join("\n")
        }
        Damage::RepeatLine(k) => {
            let i = k % lines.len().max(1);
            let mut v = lines.clone();
            if let Some(l) = lines.get(i) {
                v.insert(i, l);
            }
            v.join("\n")
        }
        Damage::Cut(k) => text.chars().take(k % (text.chars().count() + 1)).collect(),
    }
}

proptest! {
    #[test]
    fn damaged_protocols_parse_or_are_refused_with_a_short_located_reason(which in any::<usize>(), damages in proptest::collection::vec(damage(), 1..4)) {
        let protocols = shipped();
        let (name, text) = &protocols[which % protocols.len()];
        let damaged = damages.iter().fold(text.clone(), |t, d| apply(&t, d));
        if let Err(e) = Protocol::from_toml_str(&damaged, name) {
            let message = e.to_string();
            prop_assert!(message.starts_with(name.as_str()), "no location: {}", message);
            let longest = message.split(' ').map(|w| w.chars().count()).max().unwrap_or(0);
            prop_assert!(longest < MAX_SHOWN_CHARS + name.len() + 40, "a {}-char word: {:.400}", longest, message);
            prop_assert!(message.len() < 4000, "{} bytes: {:.400}", message.len(), message);
        }
    }
}
