# lienm workers as a Kubernetes Job in the work-queue pattern (deploy/README.md): N identical
# pods each run `lienm worker --exit-when-idle` against one PostgreSQL database, which is the
# queue. Completions are left unset: the Job succeeds once the pods have exited 0, which each
# does when nothing is left to claim. A pod that dies mid-job is replaced; the job it held is
# taken back once its lease runs out and resumed from its last stored point.
#
#   kubectl create secret generic lienm-db --from-literal=url='postgres://lienm:SECRET@db:5432/lienm'
#   lienm campaign jobs/campaign-cc-mesh-steps.json --db "$LIENM_DB"   # queue the work first
#   kubectl apply -f deploy/kubernetes-job.yaml
apiVersion: batch/v1
kind: Job
metadata:
  name: lienm-workers
  labels:
    app: lienm-worker
spec:
  parallelism: 4                 # N workers; one job (branch) each at a time
  backoffLimit: 20               # pod failures tolerated (a crash loses at most one point)
  template:
    metadata:
      labels:
        app: lienm-worker
    spec:
      restartPolicy: OnFailure
      # SIGTERM is a planned stop: the worker's job becomes interrupted at its next time step
      # (spending no attempt) and another worker resumes it
      terminationGracePeriodSeconds: 60
      containers:
        - name: worker
          image: registry.example/lienm:latest     # docker build --target worker -t ... .
          args: ["worker", "--concurrency", "1", "--job-threads", "1", "--lease-s", "60", "--exit-when-idle"]
          env:
            - name: LIENM_DB
              valueFrom:
                secretKeyRef:
                  name: lienm-db
                  key: url
            - name: RUST_LOG
              value: lienm=info
          resources:
            requests:
              cpu: "1"            # one job thread per worker (--job-threads 1)
              memory: 256Mi
            limits:
              memory: 1Gi
