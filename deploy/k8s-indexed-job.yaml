# A Kubernetes Indexed Job that runs a scenario's grid in 8 shards into one
# shared volume. unspool reads JOB_COMPLETION_INDEX and takes the shard count
# from UNSPOOL_SHARD_COUNT, which must equal .spec.completions.
# The pods may start in the same second: each run is taken by one process
# through a claim under /out/paper-heliogyro/.claims (atomic on NFS too), and
# the pod that finds the grid complete writes summary.parquet. A retried pod
# skips the finished runs and reruns those whose owner died (its claim goes
# stale 120 s after its last heartbeat). `unspool verify /out/paper-heliogyro`
# (exit 0: every output intact) checks the result from any pod.
apiVersion: batch/v1
kind: Job
metadata:
  name: unspool-paper-heliogyro
spec:
  completionMode: Indexed
  completions: 8
  parallelism: 8
  backoffLimit: 16          # a killed pod is retried; finished runs are skipped
  template:
    spec:
      restartPolicy: OnFailure
      containers:
        - name: unspool
          image: registry.example/unspool:latest   # an image with target/release/unspool and scenarios/
          command: ["unspool", "run", "scenarios/paper-heliogyro.toml",
                    "--out", "/out/paper-heliogyro", "--jobs", "2", "--progress", "never"]
          env:
            - name: UNSPOOL_SHARD_COUNT
              value: "8"
          resources:
            requests: { cpu: "2", memory: "1Gi" }
          volumeMounts:
            - { name: out, mountPath: /out }
      volumes:
        - name: out
          persistentVolumeClaim: { claimName: unspool-out }   # ReadWriteMany
