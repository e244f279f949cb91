//! `gamenav merge`: shard directories combined into the files an unsharded evaluation
//! writes.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};

use super::*;

/// `gamenav merge`: combines shard directories into `out`, writing exactly the files an
/// unsharded evaluation of the same plan writes.
pub fn merge(dirs: &[PathBuf], out: &Path) -> anyhow::Result<()> {
    if dirs.is_empty() {
        bail!("merge needs at least one shard directory");
    }
    let plan_text = std::fs::read_to_string(dirs[0].join("plan.txt"))
        .with_context(|| format!("{}: not an evaluation directory", dirs[0].display()))?;
    for d in &dirs[1..] {
        let t = std::fs::read_to_string(d.join("plan.txt"))
            .with_context(|| format!("{}: not an evaluation directory", d.display()))?;
        if t != plan_text {
            bail!(
                "{} holds a different evaluation plan than {}",
                d.display(),
                dirs[0].display()
            );
        }
    }
    let plan = Plan::parse(&plan_text)?;
    let names: Vec<String> = plan_text
        .lines()
        .filter_map(|l| {
            l.strip_prefix("world ")
                .and_then(|r| r.split_whitespace().next())
        })
        .map(str::to_owned)
        .collect();
    let keys = plan.keys();
    let index_of = |world: &str, method: &str, noise: f64, instance: u64| -> Option<usize> {
        let w = names.iter().position(|n| n == world)?;
        let c = plan.config_index(method, noise)?;
        keys.iter()
            .position(|k| k.world == w && k.config == c && k.instance == instance)
    };
    let mut records: Vec<Option<RunRecord>> = vec![None; keys.len()];
    let mut contacts: Vec<Vec<String>> = vec![Vec::new(); keys.len()];
    let mut curves = Curves::new();
    // The world parameters the outputs need, from the world files (as an evaluation does).
    let worlds = load_worlds(&plan)?;
    for d in dirs {
        let text = std::fs::read_to_string(d.join("runs.csv"))
            .with_context(|| format!("cannot read {}", d.join("runs.csv").display()))?;
        for line in text.lines().skip(1) {
            let rec = RunRecord::from_csv(line)
                .with_context(|| format!("{}: bad row {line:?}", d.display()))?;
            let i = index_of(&rec.world, &rec.method, rec.noise, rec.instance)
                .with_context(|| format!("{}: row outside the plan: {line:?}", d.display()))?;
            if records[i].is_some() {
                bail!("run {line:?} appears in more than one shard");
            }
            records[i] = Some(rec);
        }
        let text = std::fs::read_to_string(d.join("contacts.csv"))
            .with_context(|| format!("cannot read {}", d.join("contacts.csv").display()))?;
        for line in text.lines().skip(1) {
            let f: Vec<&str> = line.split(',').collect();
            let run = |f: &[&str]| {
                if f.len() != 10 {
                    return None;
                }
                index_of(f[0], f[2], f[3].parse().ok()?, f[1].parse().ok()?)
            };
            let i = run(&f).with_context(|| {
                format!(
                    "{}: bad contacts row or one outside the plan: {line:?}",
                    d.display()
                )
            })?;
            contacts[i].push(line.to_owned());
        }
        let sums = std::fs::read_to_string(d.join("curve_sums.csv"))
            .with_context(|| format!("cannot read {}", d.join("curve_sums.csv").display()))?;
        for line in sums.lines().skip(1) {
            let f: Vec<&str> = line.split(',').collect();
            anyhow::ensure!(f.len() == 8, "bad curve_sums row {line:?}");
            let w = names
                .iter()
                .position(|n| n == f[0])
                .with_context(|| format!("unknown world in {line:?}"))?;
            let noise: f64 = f[2].parse()?;
            let c = plan
                .config_index(f[1], noise)
                .with_context(|| format!("config outside the plan in {line:?}"))?;
            let step: usize = f[3].parse()?;
            let k = CURVE_METRICS
                .iter()
                .position(|m| *m == f[4])
                .with_context(|| format!("unknown metric in {line:?}"))?;
            let s = Sums {
                n: f[5].parse()?,
                sum: f[6].parse()?,
                sumsq: f[7].parse()?,
            };
            let max = worlds[w].max_steps as usize;
            let curve = curves
                .entry((w, c))
                .or_insert_with(|| vec![[Sums::default(); 4]; max + 1]);
            anyhow::ensure!(
                step <= max,
                "step {step} beyond the world's limit in {line:?}"
            );
            curve[step][k].merge(&s);
        }
    }
    let missing = records.iter().filter(|r| r.is_none()).count();
    if missing > 0 {
        bail!("{missing} of {} runs are in none of the shards", keys.len());
    }
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let results = Results {
        plan,
        names,
        max_steps: worlds.iter().map(|w| w.max_steps).collect(),
        ideal: worlds.iter().map(|w| w.game.ideal_distance).collect(),
        records,
        contacts,
        curves,
    };
    write_outputs(out, &results, None, &[])
}
