//! The plots carry their text with no system fonts: `run` in a process that can find no font
//! writes plot.svg whose `<text>` elements hold the title, the axis labels with units and the
//! legend, and the PNG's text pixels are really drawn (the same figure drawn with transparent
//! text differs, and only where text is: the title band is blank without it).

use mpc_testbed::report::figure::{figure, Runs};
use mpc_testbed::report::plot;
use mpc_testbed::study::Study;
use mpc_testbed::world::ControllerKind;
use std::path::Path;
use std::process::Command;

fn world(name: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("worlds")
        .join(name)
}

/// The texts of the SVG's `<text>` elements.
fn svg_texts(svg: &str) -> Vec<String> {
    svg.split("<text")
        .skip(1)
        .filter_map(|t| {
            let body = &t[t.find('>')? + 1..t.find("</text>")?];
            Some(body.trim().to_string())
        })
        .collect()
}

#[test]
fn run_plot_has_text_without_system_fonts() {
    let dir = tempfile::tempdir().unwrap();
    let empty = tempfile::tempdir().unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_mpc-testbed"))
        .args(["run"])
        .arg(world("cart_pendulum_step.toml"))
        .args(["--controller", "lqr", "--set", "sim.duration=2", "--out"])
        .arg(dir.path())
        // No font can be found: fontconfig gets an empty configuration, no home or data dirs.
        .env("FONTCONFIG_FILE", "/dev/null")
        .env("FONTCONFIG_PATH", empty.path())
        .env("HOME", empty.path())
        .env("XDG_DATA_DIRS", empty.path())
        .env("XDG_DATA_HOME", empty.path())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let svg = std::fs::read_to_string(dir.path().join("plot.svg")).unwrap();
    let texts = svg_texts(&svg);
    for label in [
        "cart_pendulum_step - lqr",
        "cart.q over its reference",
        "time (s)",
        "cart.q (m)",
        "error (m)",
        "cart.u (N)",
        "solve time (s)",
        "reference",
        "bounds +-1.5 N",
        "sample period 0.02 s",
    ] {
        assert!(
            texts.iter().any(|t| t == label),
            "no <text> '{label}' in plot.svg; texts: {texts:?}"
        );
    }
    // Tick labels: numbers on both axes.
    assert!(texts.iter().filter(|t| t.parse::<f64>().is_ok()).count() > 20);
    let png = std::fs::read(dir.path().join("plot.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    assert!(dir.path().join("report.html").is_file());
}

#[test]
fn png_text_is_drawn_from_the_embedded_font() {
    let study = Study::load(&world("cart_pendulum_step.toml"), &["sim.duration=1"]).unwrap();
    let log = study.run(ControllerKind::Lqr).unwrap();
    let runs = Runs {
        study: &study,
        runs: vec![("lqr".into(), &log)],
    };
    let fig = figure(&runs, true);
    let (w, h, with) = plot::rgb(&fig, true).unwrap();
    let (w2, h2, without) = plot::rgb(&fig, false).unwrap();
    assert_eq!((w, h), (w2, h2));
    let differ = with
        .chunks(3)
        .zip(without.chunks(3))
        .filter(|(a, b)| a != b)
        .count();
    // Every panel's title, axis labels, ticks and legend: thousands of pixels.
    assert!(differ > 5_000, "{differ} pixels differ");
    // The title band (above the panels) holds only the title: blank without text, inked with it.
    let band = |buf: &[u8]| {
        buf[..(w * 40 * 3) as usize]
            .chunks(3)
            .filter(|p| p.iter().any(|&c| c < 128))
            .count()
    };
    assert_eq!(band(&without), 0);
    assert!(band(&with) > 100, "{} dark title pixels", band(&with));
}
