//! The files an evaluation writes.

use std::path::Path;

use anyhow::Context;

use super::*;

/// What an evaluation (or a merge) holds before it is written.
pub(super) struct Results {
    pub plan: Plan,
    pub names: Vec<String>,
    pub max_steps: Vec<u64>,
    pub ideal: Vec<f64>,
    pub records: Vec<Option<RunRecord>>,
    /// Each run's `contacts.csv` rows, in run-list order.
    pub contacts: Vec<Vec<String>>,
    pub curves: Curves,
}

pub(super) fn write_atomically(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    let tmp = path.with_extension("partial");
    std::fs::write(&tmp, bytes).with_context(|| format!("cannot write {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}

pub(super) fn write_outputs(
    out: &Path,
    r: &Results,
    shard: Option<Shard>,
    failures: &[Failure],
) -> anyhow::Result<()> {
    write_atomically(&out.join("plan.txt"), r.plan.describe(&r.names).as_bytes())?;
    let shard_file = out.join("shard.txt");
    match shard {
        Some(s) => write_atomically(&shard_file, format!("{}/{}\n", s.index, s.count).as_bytes())?,
        None => {
            let _ = std::fs::remove_file(&shard_file);
        }
    }
    // runs.csv, in run-list order.
    let mut csv = String::from(table::HEADER);
    csv.push('\n');
    for rec in r.records.iter().flatten() {
        csv += &rec.to_csv();
        csv.push('\n');
    }
    write_atomically(&out.join("runs.csv"), csv.as_bytes())?;
    // contacts.csv, in run-list order.
    let mut contacts = String::from(CONTACTS_HEADER);
    contacts.push('\n');
    for line in r.contacts.iter().flatten() {
        contacts += line;
        contacts.push('\n');
    }
    write_atomically(&out.join("contacts.csv"), contacts.as_bytes())?;
    // Exact sums, for merging.
    let mut sums = String::from("world,method,noise,step,metric,n,sum,sumsq\n");
    for ((w, c), curve) in &r.curves {
        let cfg = &r.plan.configs[*c];
        for (step, row) in curve.iter().enumerate() {
            for (k, s) in row.iter().enumerate() {
                sums += &format!(
                    "{},{},{},{},{},{},{},{}\n",
                    r.names[*w],
                    cfg.method,
                    fmt_num(cfg.noise),
                    step,
                    CURVE_METRICS[k],
                    s.n,
                    s.sum,
                    s.sumsq
                );
            }
        }
    }
    write_atomically(&out.join("curve_sums.csv"), sums.as_bytes())?;
    if shard.is_some() {
        // A shard's curves and tables would be partial: `gamenav merge` writes them.
        return Ok(());
    }
    // Mean and 95% CI per world, config and step.
    let mut curves = String::from("world,method,noise,step,n");
    for m in CURVE_METRICS {
        curves += &format!(",{m}_mean,{m}_ci_low,{m}_ci_high");
    }
    curves.push('\n');
    for ((w, c), curve) in &r.curves {
        let cfg = &r.plan.configs[*c];
        for (step, row) in curve.iter().enumerate() {
            curves += &format!(
                "{},{},{},{},{}",
                r.names[*w],
                cfg.method,
                fmt_num(cfg.noise),
                step,
                row[0].n
            );
            for s in row {
                match s.mean_ci() {
                    Some((m, h)) => curves += &format!(",{:.6},{:.6},{:.6}", m, m - h, m + h),
                    None => curves += ",,,",
                }
            }
            curves.push('\n');
        }
    }
    write_atomically(&out.join("curves.csv"), curves.as_bytes())?;
    // The same curves for the Viewer.
    let series: Vec<crate::record::CurveSeries> =
        r.curves
            .iter()
            .flat_map(|((w, c), curve)| {
                let cfg = &r.plan.configs[*c];
                let config = if cfg.noise > 0.0 {
                    format!("{}_noise{}", cfg.method, fmt_num(cfg.noise))
                } else {
                    cfg.method.to_string()
                };
                CURVE_METRICS.iter().enumerate().map(move |(k, metric)| {
                    crate::record::CurveSeries {
                        world: r.names[*w].clone(),
                        metric,
                        config: config.clone(),
                        points: curve
                            .iter()
                            .enumerate()
                            .filter_map(|(step, row)| {
                                row[k].mean_ci().map(|(m, h)| (step as u64, m, h))
                            })
                            .collect(),
                        color: *c,
                    }
                })
            })
            .collect();
    crate::record::write_curves(&out.join("curves.rrd"), &r.names, &CURVE_METRICS, &series)?;
    let records: Vec<RunRecord> = r.records.iter().flatten().cloned().collect();
    let mut md = table::summary_markdown(&r.plan, &r.names, &r.ideal, &records);
    if !failures.is_empty() {
        md += &format!(
            "## Failed runs ({})\n\nEach recorded with the game's internals; replay one exactly with the command beside it (from this directory).\n\n| world | method | instance | why | recording | replay |\n|---|---|---|---|---|---|\n",
            failures.len()
        );
        for f in failures {
            md += &format!(
                "| {} | {} | {} | {} | [{}]({}) | `gamenav run --reproduce {}` |\n",
                f.world,
                f.config,
                f.instance,
                f.reasons.join(", "),
                f.recording.display(),
                f.recording.display(),
                f.recording.display()
            );
        }
    }
    write_atomically(&out.join("summary.md"), md.as_bytes())?;
    let fig_dir = out.join("figures");
    std::fs::create_dir_all(&fig_dir)?;
    for (w, name) in r.names.iter().enumerate() {
        figures::draw_world(&fig_dir, name, &r.plan.configs, &r.curves, w, r.ideal[w])?;
    }
    Ok(())
}
