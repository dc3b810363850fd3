# Alert rules for teleop cells (README, "Monitoring"). Each one fires in
# alerts_test.yml (`promtool test rules deploy/prometheus/alerts_test.yml`).
groups:
  - name: teleop-records
    rules:
      # The channel's energy S = energy in at the master's port − energy out at
      # the slave's port (thesis (1.4)); passive while S ≥ 0.
      - record: teleop:channel_energy_joules
        expr: >
          sum by (cell) (teleop_port_energy_joules{site="master"})
          - sum by (cell) (teleop_port_energy_joules{site="slave"})

  - name: teleop-alerts
    rules:
      - alert: TeleopLinkLost
        expr: teleop_link_state == 3 or increase(teleop_link_losses_total[1m]) > 0
        labels: {severity: critical}
        annotations:
          summary: "cell {{ $labels.cell }}: the {{ $labels.site }}'s link was lost"
          description: "No valid packet from the peer within the watchdog: the robot holds, the force fades, following resumes only through start-up."

      - alert: TeleopSiteDown
        expr: up{job="teleop-sites"} == 0
        for: 5s
        labels: {severity: critical}
        annotations:
          summary: "{{ $labels.instance }} does not answer the scrape"

      - alert: TeleopPassivityMarginLow
        # The wave integral's own ledger near zero, or the channel's energy
        # heading below zero within 5 minutes at its rate of the last 2 minutes.
        expr: >
          teleop_passivity_margin_joules < 0.001
          or (predict_linear(teleop:channel_energy_joules[2m], 300) < 0
              and teleop:channel_energy_joules < 0.05)
        for: 10s
        labels: {severity: warning}
        annotations:
          summary: "cell {{ $labels.cell }}: the passivity margin is running out"
          description: "Energy the channel holds is trending to zero; a negative S means the link is generating energy."

      - alert: TeleopChannelNotPassive
        expr: teleop:channel_energy_joules < -0.001
        labels: {severity: critical}
        annotations:
          summary: "cell {{ $labels.cell }}: the channel's energy is negative ({{ $value | printf \"%.3f\" }} J)"

      - alert: TeleopDeadlineMisses
        expr: increase(teleop_loop_deadline_misses_total[1m]) > 5
        labels: {severity: warning}
        annotations:
          summary: "cell {{ $labels.cell }}: the {{ $labels.site }}'s loop missed {{ $value | printf \"%.0f\" }} deadlines in a minute"

      - alert: TeleopEstopLatched
        expr: teleop_estop_latched == 1
        labels: {severity: critical}
        annotations:
          summary: "cell {{ $labels.cell }}: e-stop latched at the {{ $labels.site }}"
          description: "Cleared only locally, at each site (SIGUSR2 or the device)."

      - alert: TeleopForceLimit
        # The robot site's contact-force guard ([supervisor] contact_force_max_n).
        expr: increase(teleop_safety_events_total{event="force_limit"}[1m]) > 0
        labels: {severity: critical}
        annotations:
          summary: "cell {{ $labels.cell }}: the robot pressed over its contact-force limit"
          description: "The arm yielded and holds; it follows again only after the operator's start-up (press and release the button)."

      - alert: TeleopRecordingLoss
        expr: increase(teleop_record_dropped_total[1m]) > 0 or teleop_record_errors_total > 0
        labels: {severity: warning}
        annotations:
          summary: "cell {{ $labels.cell }}: the {{ $labels.site }}'s session recording is losing data"

      - alert: TeleopRouterDown
        expr: up{job="teleop-routers"} == 0
        for: 5s
        labels: {severity: critical}
        annotations:
          summary: "router {{ $labels.instance }} does not answer the scrape"
          description: "Sites that dial out to it cannot reach each other: their robots hold until it is back."

      - alert: TeleopCertificateExpiring
        # Sites and routers export their own certificate's expiry (0 without TLS).
        expr: (teleop_cert_expiry_timestamp_seconds - time()) < 14 * 86400 and teleop_cert_expiry_timestamp_seconds > 0
        labels: {severity: warning}
        annotations:
          summary: "{{ $labels.instance }}: the TLS certificate expires in {{ $value | humanizeDuration }}"
          description: "Issue a new one under the same CA (teleop certs --force, docs/deploy.md, \"Rotation\") and restart the node."

      - alert: TeleopUnknownIdentity
        # A node with a certificate of the CA that no cell names: access control
        # drops its messages without refusing its session.
        expr: increase(teleop_unknown_identity_total[5m]) > 0 or teleop_router_peer_links{identity="unknown"} > 0
        labels: {severity: warning}
        annotations:
          summary: "{{ $labels.instance }}: a node with a certificate no cell names is connected"

      - alert: TeleopNeverEngaged
        expr: increase(teleop_never_engaged_total[5m]) > 0
        labels: {severity: warning}
        annotations:
          summary: "cell {{ $labels.cell }}: the {{ $labels.site }} is connected but does not engage"
          description: "Access control or mismatched configurations: check both sites' [zenoh.access] / the router's [[router.cell]] and the sites' logs."

      - alert: TeleopSessionFlapping
        # The operator site closes and reopens its Zenoh session each time its
        # whole path goes (docs/links.md, "When the whole path goes").
        expr: increase(teleop_session_reopened_total[10m]) >= 3
        labels: {severity: warning}
        annotations:
          summary: "cell {{ $labels.cell }}: the {{ $labels.site }} lost its whole path to the peer {{ $value | printf \"%.0f\" }} times in 10 minutes"
          description: "Every TCP and UDP link went at once each time, and each time the robot held until start-up again: check the path (a relay, a VPN, a NAT's timeouts)."
