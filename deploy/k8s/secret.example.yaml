# The central store's credentials, for the station Deployment and the re-analysis Job.
# An example: create the real one with
#   kubectl create secret generic stagecal-central --from-literal=url=postgres://stagecal@stagecal-db:5432/stagecal --from-literal=password=...
apiVersion: v1
kind: Secret
metadata:
  name: stagecal-central
type: Opaque
stringData:
  url: postgres://stagecal@stagecal-db.lab.svc.cluster.local:5432/stagecal
  password: change-me
