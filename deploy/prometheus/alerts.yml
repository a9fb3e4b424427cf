# Alert rules for a fleet of stagecal stations, on the metrics each daemon exports at
# /metrics (README: "Many stations"; deploy/README.md, "Monitoring a fleet"). Scrape
# every station's daemon as job "stagecal"; the rules name the station by its scrape
# `instance`. Checked in CI with `promtool check rules` and unit-tested with
# `promtool test rules alerts.test.yml`.
groups:
  - name: stagecal
    rules:
      - alert: StagecalDaemonDown
        expr: up{job="stagecal"} == 0
        for: 5m
        labels:
          severity: critical
        annotations:
          summary: "stagecal daemon {{ $labels.instance }} does not answer /metrics"
          description: "No scrape of {{ $labels.instance }} succeeded for 5 minutes: sessions cannot be started or watched there."

      - alert: StagecalSamplesDropped
        # A gap in what a session acquired: a stream producer that lost samples, a DAQ
        # FIFO that overflowed. A simulated session never drops.
        expr: increase(stagecal_samples_dropped_total{job="stagecal"}[10m]) > 0
        labels:
          severity: warning
        annotations:
          summary: "a session on {{ $labels.instance }} dropped samples"
          description: "{{ $value }} samples were lost in gaps in the last 10 minutes; the session's run says where (its dropped_samples and warnings)."

      - alert: StagecalCentralStoreDown
        # The station works on (store-and-forward), but the fleet view falls behind.
        expr: stagecal_central_up{job="stagecal"} == 0
        for: 5m
        labels:
          severity: warning
        annotations:
          summary: "{{ $labels.instance }} cannot reach the central store"
          description: "Its results wait in its outbox; /healthz on the station says why (the central store's error)."

      - alert: StagecalOutboxStale
        expr: stagecal_outbox_oldest_age_seconds{job="stagecal"} > 600
        labels:
          severity: critical
        annotations:
          summary: "{{ $labels.instance }} has results waiting for over 10 minutes"
          description: "The oldest row in its outbox is {{ $value | humanizeDuration }} old; nothing is lost (the outbox is on disk), but the central store and the fleet view do not have it yet."

      - alert: StagecalStationSilent
        # A station that forwarded nothing for a day: no session ran, or what ran never
        # reached the central store. Only for stations that forward (the metric exists
        # only with [store] url).
        expr: increase(stagecal_outbox_forwarded_total{job="stagecal"}[1d]) == 0
        for: 1h
        labels:
          severity: info
        annotations:
          summary: "{{ $labels.instance }} has sent nothing to the central store in a day"
          description: "No row went from this station to the central store in 24 hours: check that it is in use and that its sessions finish."

      - alert: StagecalArchiveUploadFailing
        # Recordings wait in the station's upload queue (on disk; none is removed
        # locally before its upload verified), but the archive does not hold them yet.
        expr: stagecal_archive_pending{job="stagecal"} > 0 and stagecal_archive_up{job="stagecal"} == 0
        for: 15m
        labels:
          severity: warning
        annotations:
          summary: "{{ $labels.instance }} cannot upload its recordings to the archive"
          description: "{{ $value }} finished recording(s) wait for the archive; /healthz on the station says why (the archive's error)."
