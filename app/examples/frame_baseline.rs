//! A trivial eframe window (a heading and two labels on one panel) that appends one line per
//! frame to a file: the frame's start, milliseconds since the window opened, and eframe's CPU
//! time of the previous frame, milliseconds, tab-separated. It is the baseline for the app's
//! frame time: what any egui window of the same size costs with the same renderer and driver
//! (BENCHMARKS.md, "The app").
//!
//! ```sh
//! cargo build --profile e2e -p kamae --example frame_baseline
//! BASELINE_LOG=frames.tsv BASELINE_RENDERER=glow target/e2e/examples/frame_baseline
//! ```
//! `BASELINE_RENDERER` is `glow` (the app's renderer, the default) or `wgpu`; the window is
//! 1280 × 800 logical pixels.

use std::io::Write;

/// The window and its frame log.
struct Baseline {
    opened: std::time::Instant,
    log: std::io::BufWriter<std::fs::File>,
    frames: u64,
}

impl eframe::App for Baseline {
    fn ui(&mut self, ui: &mut egui::Ui, frame: &mut eframe::Frame) {
        let t_ms = self.opened.elapsed().as_secs_f64() * 1000.0;
        let prev_cpu_ms = frame.info().cpu_usage.unwrap_or(0.0) * 1000.0;
        // Flushed each frame: the window is closed by killing it.
        let _ = writeln!(self.log, "{}\t{t_ms:.3}\t{prev_cpu_ms:.3}", self.frames);
        let _ = self.log.flush();
        self.frames += 1;
        egui::CentralPanel::default().show(ui, |ui| {
            ui.heading("Frame baseline");
            ui.label(format!("frame {}", self.frames));
            if let Some(pointer) = ui.ctx().pointer_latest_pos() {
                ui.label(format!("pointer at {pointer:?}"));
            }
        });
    }
}

fn main() -> anyhow::Result<()> {
    let path = std::env::var_os("BASELINE_LOG").unwrap_or_else(|| "frame_baseline.tsv".into());
    let file = std::fs::File::create(&path)?;
    let renderer = match std::env::var("BASELINE_RENDERER").as_deref() {
        Ok("wgpu") => eframe::Renderer::Wgpu,
        Ok("glow") | Err(_) => eframe::Renderer::Glow,
        Ok(other) => anyhow::bail!("BASELINE_RENDERER is glow or wgpu, not {other:?}"),
    };
    let options = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default().with_inner_size([1280.0, 800.0]),
        renderer,
        ..Default::default()
    };
    let app = Baseline {
        opened: std::time::Instant::now(),
        log: std::io::BufWriter::new(file),
        frames: 0,
    };
    eframe::run_native("frame baseline", options, Box::new(|_| Ok(Box::new(app))))
        .map_err(|e| anyhow::anyhow!("could not start the window: {e}"))
}
