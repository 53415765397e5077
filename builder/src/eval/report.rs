//! The evaluation's report: Markdown tables of every row, headline first.

use super::metrics::{Cell, RefineTally};
use super::{EvalConfig, Row};

/// The report as Markdown: a headline table for the issue's goals, then every cell.
pub fn report(rows: &[Row], config: &EvalConfig, command: &str) -> String {
    use std::fmt::Write;
    let mut out = String::new();
    let pct = |c: &Cell, h: usize| format!("{:.3}", c.rate(h));
    let _ = writeln!(out, "# Retrieval quality\n");
    let _ = writeln!(
        out,
        "Measured by `kamae-builder eval` (protocol in `builder/src/eval/mod.rs`): {} query poses per setting, seed {}; every {}th trial held out for the held-out setting.\n",
        config.queries, config.seed, config.held_out_every
    );
    let _ = writeln!(out, "Command:\n\n```sh\n{command}\n```\n");
    // The columns both tables share: Hit@k in 3D and 2D, oracle, ceiling, time.
    let rates = |cell: &Cell| {
        format!(
            "{} | {} | {} | {} | {} | {} | {} | {} | {} | {:.0}",
            pct(cell, cell.hits_3d[0]),
            pct(cell, cell.hits_3d[1]),
            pct(cell, cell.hits_3d[2]),
            pct(cell, cell.hits_2d[0]),
            pct(cell, cell.hits_2d[1]),
            pct(cell, cell.hits_2d[2]),
            pct(cell, cell.oracle),
            pct(cell, cell.oracle_2d),
            pct(cell, cell.ceiling_2d),
            cell.micros_per_query()
        )
    };
    let _ = writeln!(out, "## Headline: 5% jitter\n");
    let _ = writeln!(
        out,
        "| method | setting | joints | 3D Hit@1 | 3D Hit@10 | 3D Hit@20 | 2D Hit@1 | 2D Hit@10 | 2D Hit@20 | 3D oracle | 2D oracle | 2D ceiling | us/query |"
    );
    let _ = writeln!(out, "|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for row in rows {
        for ((jitter, joints), cell) in &row.cells {
            if (*jitter - 0.05).abs() > 1e-6 || !(*joints == 10 || *joints == 6) {
                continue;
            }
            let _ = writeln!(
                out,
                "| {} | {} | {} | {} |",
                row.method,
                row.setting,
                joints,
                rates(cell)
            );
        }
    }
    refinement_table(&mut out, rows);
    let _ = writeln!(out, "\n## Every cell\n");
    let _ = writeln!(
        out,
        "| method | setting | poses / features | jitter | joints | 3D @1 | 3D @10 | 3D @20 | 2D @1 | 2D @10 | 2D @20 | 3D oracle | 2D oracle | 2D ceiling | us/query |"
    );
    let _ = writeln!(
        out,
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    );
    for row in rows {
        for ((jitter, joints), cell) in &row.cells {
            let _ = writeln!(
                out,
                "| {} | {} | {} / {} | {:.0}% | {} | {} |",
                row.method,
                row.setting,
                row.db_size.0,
                row.db_size.1,
                jitter * 100.0,
                joints,
                rates(cell)
            );
        }
    }
    out
}

/// The refinement's own numbers, over every cell of each refining row: results refined, the
/// share of solved bones inside the database's ranges (checked by the evaluation, not taken from
/// the solver), the share of the captured poses inside their ASF limits for comparison, the
/// change per solved bone, and the time per refined result.
fn refinement_table(out: &mut String, rows: &[Row]) {
    use std::fmt::Write;
    let refining: Vec<(&Row, RefineTally)> = rows
        .iter()
        .map(|row| {
            let mut tally = RefineTally::default();
            for (_, cell) in &row.cells {
                tally.results += cell.refine.results;
                tally.refined += cell.refine.refined;
                tally.bones += cell.refine.bones;
                tally.bones_in_range += cell.refine.bones_in_range;
                tally.captured_inside_asf_limits += cell.refine.captured_inside_asf_limits;
                tally.changes_deg.extend(&cell.refine.changes_deg);
                tally.micros += cell.refine.micros;
            }
            (row, tally)
        })
        .filter(|(_, tally)| tally.results > 0)
        .collect();
    if refining.is_empty() {
        return;
    }
    let _ = writeln!(out, "\n## Refinement, over every cell\n");
    let _ = writeln!(
        out,
        "| method | setting | results | refined | bones in range | captured inside ASF limits | change per bone, mean | change per bone, p95 | us per refined result |"
    );
    let _ = writeln!(out, "|---|---|---|---|---|---|---|---|---|");
    for (row, mut tally) in refining {
        let share = |n: usize, of: usize| {
            if of == 0 {
                "-".to_owned()
            } else {
                format!("{:.3}", n as f64 / of as f64)
            }
        };
        tally.changes_deg.sort_by(f32::total_cmp);
        let mean = tally.changes_deg.iter().map(|&c| f64::from(c)).sum::<f64>()
            / tally.changes_deg.len().max(1) as f64;
        let p95 = tally
            .changes_deg
            .get(
                (tally.changes_deg.len() * 95 / 100).min(tally.changes_deg.len().saturating_sub(1)),
            )
            .copied()
            .unwrap_or(0.0);
        let _ = writeln!(
            out,
            "| {} | {} | {} | {} | {} | {} | {:.1}° | {:.1}° | {:.0} |",
            row.method,
            row.setting,
            tally.results,
            share(tally.refined, tally.results),
            share(tally.bones_in_range, tally.bones),
            share(tally.captured_inside_asf_limits, tally.results),
            mean,
            p95,
            tally.micros / tally.results.max(1) as f64
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn report_rows_have_as_many_columns_as_their_headers() {
        let cell = Cell {
            queries: 4,
            hits_3d: [1, 2, 3],
            hits_2d: [2, 3, 4],
            oracle: 4,
            oracle_2d: 2,
            ceiling_2d: 3,
            total_micros: 400.0,
            refine: RefineTally {
                results: 2,
                refined: 1,
                bones: 4,
                bones_in_range: 4,
                captured_inside_asf_limits: 1,
                changes_deg: vec![1.0, 2.0, 3.0, 4.0],
                micros: 10.0,
            },
        };
        let cells = vec![((0.05, 10), cell.clone()), ((0.0, 4), cell)];
        let rows = [Row {
            method: "m".into(),
            setting: "in-database",
            db_size: (10, 240),
            cells,
        }];
        let config = EvalConfig {
            inputs: vec![],
            queries: 4,
            seed: 1,
            held_out_every: 10,
            dense_views: false,
            refine_sweep: false,
            only_methods: String::new(),
            bone_change: crate::eval::BONE_CHANGE,
        };
        let text = report(&rows, &config, "kamae-builder eval x");
        let mut header_columns = 0;
        let mut checked = 0;
        for line in text.lines().filter(|l| l.starts_with('|')) {
            let columns = line.matches('|').count();
            if line.starts_with("| method") {
                header_columns = columns;
            } else {
                assert_eq!(columns, header_columns, "{line}");
                checked += 1;
            }
        }
        // Three separator lines, one headline row (5% jitter, 10 joints), one refinement row
        // and two full rows.
        assert_eq!(checked, 7);
        // The refinement row: 4 results (2 per cell), 2 refined, 8 bones all in range, changes
        // 1..4 twice (mean 2.5, p95 the 8th of 8 sorted: 4.0), 20 us over 4 results.
        assert!(
            text.contains("| m | in-database | 4 | 0.500 | 1.000 | 0.500 | 2.5° | 4.0° | 5 |"),
            "{text}"
        );
        assert!(text.contains("| m | in-database | 10 | 0.250 | 0.500 | 0.750 | 0.500 | 0.750 | 1.000 | 1.000 | 0.500 | 0.750 | 100 |"), "{text}");
    }
}
