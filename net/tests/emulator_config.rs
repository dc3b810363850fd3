//! Link configurations: serde parsing with unknown fields refused, and validation
//! errors that name the offending field and value.

use teleop_net::emulator::{
    Blackout, DelayDistribution, DeliveryOrder, EmulatorError, LinkConfig, LinkEmulator, LinkSpec,
    LossConfig, TraceConfig, TraceEnd,
};

fn field_of(e: EmulatorError) -> (String, String) {
    match e {
        EmulatorError::InvalidField { field, value, .. } => (field, value),
        other => panic!("expected InvalidField, got {other}"),
    }
}

#[test]
fn documented_json_example_parses_into_the_described_link() {
    let json = r#"{ "delay": { "mean_ms": 100, "jitter_ms": 30, "distribution": "normal",
                     "order": "fifo" },
        "loss": { "model": "gilbert-elliott", "p": 0.025, "r": 0.25 },
        "duplicate": { "probability": 0.01 },
        "rate": { "bytes_per_s": 125000, "queue_bytes": 32000 },
        "blackouts": [ { "start_s": 10, "end_s": 12 } ] }"#;
    let c: LinkConfig = serde_json::from_str(json).unwrap();
    assert_eq!(c.delay.distribution, DelayDistribution::Normal);
    assert_eq!(c.delay.jitter_ms, 30.0);
    assert_eq!(c.delay.order, DeliveryOrder::Fifo);
    assert_eq!(
        c.loss,
        LossConfig::GilbertElliott {
            p: 0.025,
            r: Some(0.25),
            one_minus_h: 1.0,
            one_minus_k: 0.0
        }
    );
    assert_eq!(
        c.blackouts,
        vec![Blackout {
            start_s: 10.0,
            end_s: 12.0
        }]
    );
    assert_eq!(c.max_datagram, 1500);
    LinkEmulator::new(c, 1).unwrap();
    let empty: LinkConfig = serde_json::from_str("{}").unwrap();
    assert_eq!(empty, LinkConfig::default());
}

#[test]
fn unknown_fields_and_models_are_refused_by_name() {
    for (json, name) in [
        (r#"{ "dealy": {} }"#, "dealy"),
        (r#"{ "delay": { "mean": 3 } }"#, "mean"),
        (
            r#"{ "loss": { "model": "bernoulli", "p": 0.1, "q": 2 } }"#,
            "q",
        ),
        (r#"{ "loss": { "model": "markov", "p": 0.1 } }"#, "markov"),
        (r#"{ "delay": { "distribution": "cauchy" } }"#, "cauchy"),
        (r#"{ "delay": { "order": "sorted" } }"#, "sorted"),
        (r#"{ "delay": { "in_order": true } }"#, "in_order"),
    ] {
        let e = serde_json::from_str::<LinkConfig>(json)
            .unwrap_err()
            .to_string();
        assert!(e.contains(name), "{json}: {e}");
    }
}

#[test]
fn out_of_range_settings_are_refused_with_field_and_value() {
    let d = LinkConfig::default;
    let cases: Vec<(LinkConfig, &str, &str)> = vec![
        (
            LinkConfig {
                loss: LossConfig::Bernoulli {
                    p: 1.5,
                    correlation: 0.0,
                },
                ..d()
            },
            "loss.p",
            "1.5",
        ),
        (
            LinkConfig {
                loss: LossConfig::GilbertElliott {
                    p: 0.1,
                    r: Some(-0.2),
                    one_minus_h: 1.0,
                    one_minus_k: 0.0,
                },
                ..d()
            },
            "loss.r",
            "-0.2",
        ),
        (
            {
                let mut c = d();
                c.delay.jitter_ms = f64::NAN;
                c
            },
            "delay.jitter_ms",
            "NaN",
        ),
        (
            {
                let mut c = d();
                c.delay.mean_ms = -1.0;
                c
            },
            "delay.mean_ms",
            "-1",
        ),
        (
            {
                let mut c = d();
                c.delay.correlation = 1.0;
                c
            },
            "delay.correlation",
            "1",
        ),
        (
            {
                let mut c = d();
                c.reorder.gap = 0;
                c
            },
            "reorder.gap",
            "0",
        ),
        (
            {
                let mut c = d();
                c.duplicate.probability = f64::INFINITY;
                c
            },
            "duplicate.probability",
            "inf",
        ),
        (
            LinkConfig {
                max_datagram: 0,
                ..d()
            },
            "max_datagram",
            "0",
        ),
        (
            LinkConfig {
                queue_capacity: 0,
                ..d()
            },
            "queue_capacity",
            "0",
        ),
        (
            // Each bound alone holds; the in-flight store they make does not.
            LinkConfig {
                queue_capacity: 1 << 20,
                max_datagram: 65_507,
                ..d()
            },
            "queue_capacity × max_datagram",
            "1048576 × 65507 bytes",
        ),
        (
            LinkConfig {
                blackouts: vec![
                    Blackout {
                        start_s: 1.0,
                        end_s: 2.0,
                    },
                    Blackout {
                        start_s: 5.0,
                        end_s: 4.0,
                    },
                ],
                ..d()
            },
            "blackouts[1].end_s",
            "4",
        ),
    ];
    for (config, field, value) in cases {
        let e = LinkEmulator::new(config.clone(), 0).unwrap_err();
        let msg = e.to_string();
        assert!(msg.contains(field) && msg.contains(value), "{msg}");
        assert_eq!(field_of(e), (field.to_string(), value.to_string()));
        assert!(config.validate().is_err());
    }
}

#[test]
fn bad_traces_are_refused_with_line_and_column() {
    let c = LinkConfig {
        trace: Some(TraceConfig::inline(
            "delay_ms,lost\n10,0\n10,x\n",
            TraceEnd::Hold,
        )),
        ..LinkConfig::default()
    };
    match LinkEmulator::new(c, 0).unwrap_err() {
        EmulatorError::Trace { error, .. } => {
            assert_eq!((error.line, error.column, error.name), (3, 2, "lost"));
        }
        other => panic!("{other}"),
    }
    let c = LinkConfig {
        trace: Some(TraceConfig {
            path: Some("/nonexistent/trace.csv".into()),
            csv: None,
            end: TraceEnd::Loop,
        }),
        ..LinkConfig::default()
    };
    let e = LinkEmulator::new(c, 0).unwrap_err();
    assert!(matches!(e, EmulatorError::TraceIo { .. }), "{e}");
    assert!(e.to_string().contains("/nonexistent/trace.csv"));
    let c = LinkConfig {
        trace: Some(TraceConfig::default()),
        ..LinkConfig::default()
    };
    assert_eq!(field_of(LinkEmulator::new(c, 0).unwrap_err()).0, "trace");
}

#[test]
fn profiles_parse_from_str_and_unknown_names_list_the_known_ones() {
    let wifi: LinkConfig = "wifi".parse().unwrap();
    assert_eq!(wifi, LinkConfig::profile("wifi").unwrap());
    let e = "moon".parse::<LinkConfig>().unwrap_err();
    match &e {
        EmulatorError::UnknownProfile { name, known } => {
            assert_eq!(name, "moon");
            for n in teleop_net::emulator::PROFILE_NAMES {
                assert!(known.contains(n));
            }
        }
        other => panic!("{other}"),
    }
    // Overrides on top of a profile are plain field updates.
    let c = LinkConfig {
        loss: LossConfig::bursty(0.1, 3.0),
        ..LinkConfig::profile("transatlantic").unwrap()
    };
    assert_eq!(c.delay.mean_ms, 40.0);
    assert!((c.loss.stationary_loss_rate() - 0.1).abs() < 1e-12);
    LinkEmulator::new(c, 0).unwrap();
}

#[test]
fn link_spec_applies_section_overrides_on_top_of_a_profile() {
    let spec: LinkSpec = serde_json::from_str(
        r#"{ "profile": "mobile-bad", "loss": { "model": "bernoulli", "p": 0.3 },
             "blackouts": [ { "start_s": 1, "end_s": 2 } ] }"#,
    )
    .unwrap();
    let c = spec.resolve().unwrap();
    let base = LinkConfig::profile("mobile-bad").unwrap();
    assert_eq!(
        c.loss,
        LossConfig::Bernoulli {
            p: 0.3,
            correlation: 0.0
        }
    );
    assert_eq!(c.delay, base.delay);
    assert_eq!(c.rate, base.rate);
    assert_eq!(c.blackouts.len(), 1);
    let ideal: LinkSpec = serde_json::from_str("{}").unwrap();
    assert_eq!(ideal.resolve().unwrap(), LinkConfig::default());
    let bad: LinkSpec = serde_json::from_str(r#"{ "profile": "moon" }"#).unwrap();
    assert!(matches!(
        bad.resolve(),
        Err(EmulatorError::UnknownProfile { .. })
    ));
    let bad: LinkSpec =
        serde_json::from_str(r#"{ "loss": { "model": "bernoulli", "p": 2 } }"#).unwrap();
    assert_eq!(field_of(bad.resolve().unwrap_err()).0, "loss.p");
    let e = serde_json::from_str::<LinkSpec>(r#"{ "profil": "wifi" }"#).unwrap_err();
    assert!(e.to_string().contains("profil"), "{e}");
}

#[test]
fn delivery_order_parses_by_name_and_wrong_values_name_the_expected_ones() {
    for (text, order) in [
        ("jitter", DeliveryOrder::Jitter),
        ("fifo", DeliveryOrder::Fifo),
    ] {
        let c: LinkConfig =
            serde_json::from_str(&format!(r#"{{ "delay": {{ "order": "{text}" }} }}"#)).unwrap();
        assert_eq!(c.delay.order, order);
    }
    let e = serde_json::from_str::<LinkConfig>(r#"{ "delay": { "order": "sorted" } }"#)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("sorted") && e.contains("jitter") && e.contains("fifo"),
        "{e}"
    );
    // TOML, as scenario files are: the error points at the key and says what was
    // wanted, or names the unknown value or key and the choices.
    let c: LinkConfig = toml::from_str(
        "delay = { mean_ms = 100.0, jitter_ms = 30.0, distribution = \"normal\", order = \"fifo\" }",
    )
    .unwrap();
    assert_eq!(c.delay.order, DeliveryOrder::Fifo);
    let e = toml::from_str::<LinkConfig>("[delay]\norder = true\n")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("line 2, column 9") && e.contains("order = true") && e.contains("wanted string"),
        "{e}"
    );
    let e = toml::from_str::<LinkConfig>("[delay]\norder = \"sorted\"\n")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("order") && e.contains("sorted") && e.contains("fifo"),
        "{e}"
    );
    let e = toml::from_str::<LinkConfig>("[delay]\nin_order = true\n")
        .unwrap_err()
        .to_string();
    assert!(e.contains("in_order") && e.contains("order"), "{e}");
    let spec: LinkSpec =
        serde_json::from_str(r#"{ "profile": "satellite", "delay": { "mean_ms": 5 } }"#).unwrap();
    // A delay section replaces the profile's whole: its order is the default.
    assert_eq!(spec.resolve().unwrap().delay.order, DeliveryOrder::Jitter);
}
