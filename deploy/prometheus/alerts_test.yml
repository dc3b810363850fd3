# promtool test rules deploy/prometheus/alerts_test.yml: every alert of
# alerts.yml fires on a series that causes its condition, and not before.
rule_files:
  - alerts.yml
evaluation_interval: 1s

tests:
  - name: link lost
    interval: 1s
    input_series:
      - series: 'teleop_link_state{cell="c1",site="slave",job="teleop-sites",instance="s:9101"}'
        values: '1x9 3x5'
      - series: 'teleop_link_losses_total{cell="c1",site="slave",job="teleop-sites",instance="s:9101"}'
        values: '0x9 1x5'
    alert_rule_test:
      - eval_time: 5s
        alertname: TeleopLinkLost
        exp_alerts: []
      - eval_time: 12s
        alertname: TeleopLinkLost
        exp_alerts:
          - exp_labels: {severity: critical, cell: c1, site: slave, job: teleop-sites, instance: "s:9101"}
            exp_annotations:
              summary: "cell c1: the slave's link was lost"
              description: "No valid packet from the peer within the watchdog: the robot holds, the force fades, following resumes only through start-up."

  - name: site down
    interval: 1s
    input_series:
      - series: 'up{job="teleop-sites",instance="s:9101"}'
        values: '1x4 0x10'
    alert_rule_test:
      - eval_time: 6s
        alertname: TeleopSiteDown
        exp_alerts: []
      - eval_time: 12s
        alertname: TeleopSiteDown
        exp_alerts:
          - exp_labels: {severity: critical, job: teleop-sites, instance: "s:9101"}
            exp_annotations:
              summary: "s:9101 does not answer the scrape"

  - name: passivity margin of the wave integral runs out
    interval: 1s
    input_series:
      - series: 'teleop_passivity_margin_joules{cell="c1",site="slave"}'
        values: '0.5x9 0.0005x20'
    alert_rule_test:
      - eval_time: 8s
        alertname: TeleopPassivityMarginLow
        exp_alerts: []
      - eval_time: 25s
        alertname: TeleopPassivityMarginLow
        exp_alerts:
          - exp_labels: {severity: warning, cell: c1, site: slave}
            exp_annotations:
              summary: "cell c1: the passivity margin is running out"
              description: "Energy the channel holds is trending to zero; a negative S means the link is generating energy."

  - name: the channel's energy trends to zero, then goes negative
    interval: 1s
    input_series:
      # Master port: 1 J in, steady. Slave port: out 0.875 J, rising 2 mJ/s: S
      # falls from 0.125 J through 0.05 J (at 37.5 s) and below 0 at 62.5 s,
      # then holds at -0.015 J from 65 s. promtool evaluates the recording
      # group and the alert group in no fixed order, so an alert may see the
      # recorded S of one evaluation earlier: the plateau keeps the
      # annotation's value at 70 s the same either way.
      - series: 'teleop_port_energy_joules{cell="c1",site="master"}'
        values: '1x80'
      - series: 'teleop_port_energy_joules{cell="c1",site="slave"}'
        values: '0.875+0.002x64 1.015x15'
    alert_rule_test:
      - eval_time: 10s
        alertname: TeleopPassivityMarginLow
        exp_alerts: []
      - eval_time: 30s
        alertname: TeleopPassivityMarginLow
        exp_alerts: []
      - eval_time: 55s
        alertname: TeleopPassivityMarginLow
        exp_alerts:
          - exp_labels: {severity: warning, cell: c1}
            exp_annotations:
              summary: "cell c1: the passivity margin is running out"
              description: "Energy the channel holds is trending to zero; a negative S means the link is generating energy."
      - eval_time: 55s
        alertname: TeleopChannelNotPassive
        exp_alerts: []
      - eval_time: 70s
        alertname: TeleopChannelNotPassive
        exp_alerts:
          - exp_labels: {severity: critical, cell: c1}
            exp_annotations:
              summary: "cell c1: the channel's energy is negative (-0.015 J)"
    promql_expr_test:
      - expr: teleop:channel_energy_joules
        eval_time: 0s
        exp_samples:
          - labels: 'teleop:channel_energy_joules{cell="c1"}'
            value: 0.125

  - name: deadline misses
    interval: 1s
    input_series:
      - series: 'teleop_loop_deadline_misses_total{cell="c1",site="master"}'
        values: '0x30 0+1x30'
    alert_rule_test:
      - eval_time: 30s
        alertname: TeleopDeadlineMisses
        exp_alerts: []
      - eval_time: 50s
        alertname: TeleopDeadlineMisses
        exp_alerts:
          - exp_labels: {severity: warning, cell: c1, site: master}
            exp_annotations:
              summary: "cell c1: the master's loop missed 19 deadlines in a minute"

  - name: e-stop latched
    interval: 1s
    input_series:
      - series: 'teleop_estop_latched{cell="c1",site="master"}'
        values: '0x4 1x4'
    alert_rule_test:
      - eval_time: 3s
        alertname: TeleopEstopLatched
        exp_alerts: []
      - eval_time: 6s
        alertname: TeleopEstopLatched
        exp_alerts:
          - exp_labels: {severity: critical, cell: c1, site: master}
            exp_annotations:
              summary: "cell c1: e-stop latched at the master"
              description: "Cleared only locally, at each site (SIGUSR2 or the device)."

  - name: contact-force guard
    interval: 1s
    input_series:
      - series: 'teleop_safety_events_total{cell="c1",site="slave",event="force_limit"}'
        values: '0x9 30x10'
    alert_rule_test:
      - eval_time: 5s
        alertname: TeleopForceLimit
        exp_alerts: []
      - eval_time: 15s
        alertname: TeleopForceLimit
        exp_alerts:
          - exp_labels: {severity: critical, cell: c1, site: slave, event: force_limit}
            exp_annotations:
              summary: "cell c1: the robot pressed over its contact-force limit"
              description: "The arm yielded and holds; it follows again only after the operator's start-up (press and release the button)."

  - name: recording loss
    interval: 1s
    input_series:
      - series: 'teleop_record_dropped_total{cell="c1",site="slave",cause="batch"}'
        values: '0x9 12x10'
      - series: 'teleop_record_errors_total{cell="c1",site="slave"}'
        values: '0x19'
    alert_rule_test:
      - eval_time: 5s
        alertname: TeleopRecordingLoss
        exp_alerts: []
      - eval_time: 15s
        alertname: TeleopRecordingLoss
        exp_alerts:
          - exp_labels: {severity: warning, cell: c1, site: slave, cause: batch}
            exp_annotations:
              summary: "cell c1: the slave's session recording is losing data"

  - name: router down
    interval: 1s
    input_series:
      - series: 'up{job="teleop-routers",instance="cloud:9200"}'
        values: '1x4 0x10'
    alert_rule_test:
      - eval_time: 3s
        alertname: TeleopRouterDown
        exp_alerts: []
      - eval_time: 12s
        alertname: TeleopRouterDown
        exp_alerts:
          - exp_labels: {severity: critical, job: teleop-routers, instance: "cloud:9200"}
            exp_annotations:
              summary: "router cloud:9200 does not answer the scrape"
              description: "Sites that dial out to it cannot reach each other: their robots hold until it is back."

  - name: certificate expiring
    interval: 1s
    input_series:
      # Expires at t = 1000000 s (11.6 days from the start); another in a year; none.
      - series: 'teleop_cert_expiry_timestamp_seconds{instance="robot:9102",cell="c1",site="slave"}'
        values: '1000000x10'
      - series: 'teleop_cert_expiry_timestamp_seconds{instance="ops:9101",cell="c1",site="master"}'
        values: '31536000x10'
      - series: 'teleop_cert_expiry_timestamp_seconds{instance="lab:9103",cell="c2",site="master"}'
        values: '0x10'
    alert_rule_test:
      - eval_time: 5s
        alertname: TeleopCertificateExpiring
        exp_alerts:
          - exp_labels: {severity: warning, instance: "robot:9102", cell: c1, site: slave}
            exp_annotations:
              summary: "robot:9102: the TLS certificate expires in 11d 13h 46m 35s"
              description: "Issue a new one under the same CA (teleop certs --force, docs/deploy.md, \"Rotation\") and restart the node."

  - name: unknown identity
    interval: 1s
    input_series:
      - series: 'teleop_unknown_identity_total{instance="robot:9102",cell="c1",site="slave"}'
        values: '0x5 1x10'
      - series: 'teleop_router_peer_links{instance="cloud:9200",identity="unknown"}'
        values: '0x16'
    alert_rule_test:
      - eval_time: 3s
        alertname: TeleopUnknownIdentity
        exp_alerts: []
      - eval_time: 10s
        alertname: TeleopUnknownIdentity
        exp_alerts:
          - exp_labels: {severity: warning, instance: "robot:9102", cell: c1, site: slave}
            exp_annotations:
              summary: "robot:9102: a node with a certificate no cell names is connected"

  - name: never engaged
    interval: 1s
    input_series:
      - series: 'teleop_never_engaged_total{instance="ops:9101",cell="c1",site="master"}'
        values: '0x5 1x10'
    alert_rule_test:
      - eval_time: 3s
        alertname: TeleopNeverEngaged
        exp_alerts: []
      - eval_time: 10s
        alertname: TeleopNeverEngaged
        exp_alerts:
          - exp_labels: {severity: warning, instance: "ops:9101", cell: c1, site: master}
            exp_annotations:
              summary: "cell c1: the master is connected but does not engage"
              description: "Access control or mismatched configurations: check both sites' [zenoh.access] / the router's [[router.cell]] and the sites' logs."

  - name: session flapping
    interval: 1m
    input_series:
      - series: 'teleop_session_reopened_total{instance="ops:9101",cell="c1",site="master"}'
        values: '0 1 1 2 2 3 3 3 3 3 3 3 3 3 3 3 3 3 3 3'
    alert_rule_test:
      - eval_time: 4m
        alertname: TeleopSessionFlapping
        exp_alerts: []
      - eval_time: 6m
        alertname: TeleopSessionFlapping
        exp_alerts:
          - exp_labels: {severity: warning, instance: "ops:9101", cell: c1, site: master}
            exp_annotations:
              summary: "cell c1: the master lost its whole path to the peer 3 times in 10 minutes"
              description: "Every TCP and UDP link went at once each time, and each time the robot held until start-up again: check the path (a relay, a VPN, a NAT's timeouts)."
      - eval_time: 19m
        alertname: TeleopSessionFlapping
        exp_alerts: []
