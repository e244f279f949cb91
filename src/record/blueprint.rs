//! The Viewer's layout of a run's recording, and the robots' colours.

use rerun::blueprint::components::{PanelState, PlayState};
use rerun::blueprint::{
    Blueprint, BlueprintPanel, Grid, Horizontal, SelectionPanel, Spatial2DView, Tabs, TimePanel,
    TimeSeriesView,
};

/// A distinct colour per robot (golden-ratio hues).
pub fn robot_color(i: usize) -> rerun::Color {
    let h = (i as f64 * 0.618_033_988_75).fract() * 6.0;
    let (s, v) = (0.65, 0.9);
    let c = v * s;
    let x = c * (1.0 - ((h % 2.0) - 1.0).abs());
    let (r, g, b) = match h as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = v - c;
    let to = |u: f64| ((u + m) * 255.0).round() as u8;
    rerun::Color::from_rgb(to(r), to(g), to(b))
}

/// The Viewer layout: the world beside the team metrics first; the game's internals in
/// second tabs (the world with every robot's strategy, estimates and sensing disk, and the
/// robots' cost terms), hidden until their tab is opened.
pub fn blueprint() -> Blueprint {
    blueprint_with_user_metrics(false)
}

/// [`blueprint`], with a plot of the run's own metrics (`/metrics/user`) when `user`.
pub fn blueprint_with_user_metrics(user: bool) -> Blueprint {
    let plot = |title: &str, origin: &str| TimeSeriesView::new(title).with_origin(origin).into();
    // The robots' velocity arrows start at the robots: their origins are the robots'
    // positions, mapped in the viewer rather than written twice per frame.
    let robots = || {
        use rerun::blueprint::VisualizableArchetype as _;
        [
            rerun::Points2D::update_fields().visualizer(),
            rerun::Arrows2D::update_fields()
                .visualizer()
                .with_mappings([
                    rerun::blueprint::components::VisualizerComponentMapping::from(
                        rerun::blueprint::VisualizerComponentMapping::new_source_component(
                            "Arrows2D:origins",
                            "Points2D:positions",
                        ),
                    ),
                ]),
        ]
    };
    Blueprint::new(
        Horizontal::new([
            Tabs::new([
                Spatial2DView::new("World")
                    .with_origin("/")
                    .with_contents(["+ /world/**", "- /world/internals/**"])
                    .with_overrides("world/robots", robots())
                    .into(),
                Spatial2DView::new("World + game internals")
                    .with_origin("/")
                    .with_contents(["+ /world/**"])
                    .with_overrides("world/robots", robots())
                    .into(),
            ])
            .into(),
            Tabs::new([
                Grid::new(
                    [
                    plot("Cohesion: mean pairwise distance (m)", "/metrics/cohesion"),
                    plot("Connectivity: 100·λ2/N (%)", "/metrics/connectivity"),
                    plot("Nearest obstacle (m)", "/metrics/nearest_obstacle"),
                    plot("Distance to goal (m)", "/metrics/distance_to_goal"),
                    plot("Contacts (pairs)", "/metrics/contacts"),
                    plot("Method's reported values", "/metrics/method"),
                    plot("Nash gap of the games", "/metrics/method/nash_gap"),
                    plot("Estimation error (m)", "/metrics/estimation"),
                    ]
                    .into_iter()
                    .chain(user.then(|| plot("Your metrics", "/metrics/user"))),
                )
                .with_grid_columns(2)
                .with_name("Team metrics")
                .into(),
                TimeSeriesView::new(
                    "Robots: the method's values (game: cost terms, Nash gap, iterations, estimation error)",
                )
                .with_origin("/robots")
                .into(),
            ])
            .into(),
        ])
        .with_column_shares([0.55, 0.45]),
    )
    .with_blueprint_panel(BlueprintPanel::new().with_state(PanelState::Collapsed))
    .with_selection_panel(SelectionPanel::new().with_state(PanelState::Collapsed))
    .with_time_panel(
        TimePanel::new()
            .with_state(PanelState::Expanded)
            .with_timeline("step")
            .with_play_state(PlayState::Following),
    )
}
