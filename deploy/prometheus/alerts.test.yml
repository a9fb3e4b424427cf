# promtool test rules deploy/prometheus/alerts.test.yml (run from this directory by CI):
# each alert fires on the series that should raise it, after its `for`, and stays quiet
# on a healthy station.
rule_files:
  - alerts.yml
evaluation_interval: 1m
tests:
  - interval: 1m
    input_series:
      - series: 'up{job="stagecal", instance="bench-1:8750"}'
        values: '1 1 0 0 0 0 0 0 0 0'
      - series: 'up{job="stagecal", instance="bench-2:8750"}'
        values: '1 1 1 1 1 1 1 1 1 1'
    alert_rule_test:
      - eval_time: 5m
        alertname: StagecalDaemonDown
        exp_alerts: []
      - eval_time: 8m
        alertname: StagecalDaemonDown
        exp_alerts:
          - exp_labels:
              severity: critical
              job: stagecal
              instance: bench-1:8750
            exp_annotations:
              summary: "stagecal daemon bench-1:8750 does not answer /metrics"
              description: "No scrape of bench-1:8750 succeeded for 5 minutes: sessions cannot be started or watched there."

  - interval: 1m
    input_series:
      - series: 'stagecal_samples_dropped_total{job="stagecal", instance="bench-1:8750"}'
        values: '0 0 0 120 120 120 120 120 120 120 120 120 120 120 120 120 120 120'
      - series: 'stagecal_samples_dropped_total{job="stagecal", instance="bench-2:8750"}'
        values: '0x17'
    alert_rule_test:
      - eval_time: 2m
        alertname: StagecalSamplesDropped
        exp_alerts: []
      - eval_time: 4m
        alertname: StagecalSamplesDropped
        exp_alerts:
          - exp_labels:
              severity: warning
              job: stagecal
              instance: bench-1:8750
            exp_annotations:
              summary: "a session on bench-1:8750 dropped samples"
              description: "120 samples were lost in gaps in the last 10 minutes; the session's run says where (its dropped_samples and warnings)."
      - eval_time: 16m
        alertname: StagecalSamplesDropped
        exp_alerts: []

  - interval: 1m
    input_series:
      - series: 'stagecal_central_up{job="stagecal", instance="bench-1:8750"}'
        values: '1 0 0 0 0 0 0 0 1 1'
      - series: 'stagecal_outbox_oldest_age_seconds{job="stagecal", instance="bench-1:8750"}'
        values: '0 60 120 180 240 300 360 420 0 0'
      - series: 'stagecal_outbox_oldest_age_seconds{job="stagecal", instance="bench-2:8750"}'
        values: '0+120x9'
    alert_rule_test:
      - eval_time: 4m
        alertname: StagecalCentralStoreDown
        exp_alerts: []
      - eval_time: 7m
        alertname: StagecalCentralStoreDown
        exp_alerts:
          - exp_labels:
              severity: warning
              job: stagecal
              instance: bench-1:8750
            exp_annotations:
              summary: "bench-1:8750 cannot reach the central store"
              description: "Its results wait in its outbox; /healthz on the station says why (the central store's error)."
      - eval_time: 9m
        alertname: StagecalCentralStoreDown
        exp_alerts: []
      - eval_time: 5m
        alertname: StagecalOutboxStale
        exp_alerts: []
      - eval_time: 6m
        alertname: StagecalOutboxStale
        exp_alerts:
          - exp_labels:
              severity: critical
              job: stagecal
              instance: bench-2:8750
            exp_annotations:
              summary: "bench-2:8750 has results waiting for over 10 minutes"
              description: "The oldest row in its outbox is 12m 0s old; nothing is lost (the outbox is on disk), but the central store and the fleet view do not have it yet."

  - interval: 1h
    input_series:
      - series: 'stagecal_outbox_forwarded_total{job="stagecal", instance="bench-1:8750"}'
        values: '0+10x50'
      - series: 'stagecal_outbox_forwarded_total{job="stagecal", instance="bench-2:8750"}'
        values: '0+10x10 100x40'
    alert_rule_test:
      - eval_time: 30h
        alertname: StagecalStationSilent
        exp_alerts: []
      - eval_time: 36h
        alertname: StagecalStationSilent
        exp_alerts:
          - exp_labels:
              severity: info
              job: stagecal
              instance: bench-2:8750
            exp_annotations:
              summary: "bench-2:8750 has sent nothing to the central store in a day"
              description: "No row went from this station to the central store in 24 hours: check that it is in use and that its sessions finish."

  - interval: 1m
    input_series:
      - series: 'stagecal_archive_up{job="stagecal", instance="bench-1:8750"}'
        values: '1 0x20 1 1'
      - series: 'stagecal_archive_pending{job="stagecal", instance="bench-1:8750"}'
        values: '0 2x20 0 0'
      # Down with nothing to send (no upload failed for want of one): quiet.
      - series: 'stagecal_archive_up{job="stagecal", instance="bench-2:8750"}'
        values: '0x22'
      - series: 'stagecal_archive_pending{job="stagecal", instance="bench-2:8750"}'
        values: '0x22'
    alert_rule_test:
      - eval_time: 15m
        alertname: StagecalArchiveUploadFailing
        exp_alerts: []
      - eval_time: 17m
        alertname: StagecalArchiveUploadFailing
        exp_alerts:
          - exp_labels:
              severity: warning
              job: stagecal
              instance: bench-1:8750
            exp_annotations:
              summary: "bench-1:8750 cannot upload its recordings to the archive"
              description: "2 finished recording(s) wait for the archive; /healthz on the station says why (the archive's error)."
      - eval_time: 22m
        alertname: StagecalArchiveUploadFailing
        exp_alerts: []
