# Prometheus for teleop: scrapes both sites of every cell, the routers (and the
# relay when one runs), evaluates the alert rules. Targets come from files, so adding a cell or
# moving a site is a file edit that Prometheus picks up without a restart:
#   targets/sites.json  [{"targets": ["robot-host:9101"], "labels": {"cell": "lab1"}}, ...]
#   targets/routers.json the `teleop router` [router] metrics endpoints
#   targets/relays.json the `teleop netem --metrics` endpoints, if any
# Every teleop series already carries `cell` and `site` labels of its own.
global:
  scrape_interval: 1s        # the sites are cheap to scrape; link losses last ~1 s
  evaluation_interval: 1s
  scrape_timeout: 900ms

rule_files:
  - alerts.yml

scrape_configs:
  - job_name: teleop-sites
    file_sd_configs:
      - files: [targets/sites.json]
        refresh_interval: 10s
  - job_name: teleop-routers
    file_sd_configs:
      - files: [targets/routers.json]
        refresh_interval: 10s
  - job_name: teleop-relays
    file_sd_configs:
      - files: [targets/relays.json]
        refresh_interval: 10s
