# Sharded `flexarm sweep` on Kubernetes: an Indexed Job (one pod per shard, the shard number
# from JOB_COMPLETION_INDEX, 0-based) writing to a shared ReadWriteMany volume, and a
# follow-up Job that merges the shards once the shard Job has completed.
#
#   kubectl apply -f examples/cluster/k8s_sweep_job.yaml -l 'step!=merge'  # PVC + shard Job
#   kubectl wait --for=condition=complete --timeout=24h job/flexarm-sweep
#   kubectl apply -f examples/cluster/k8s_sweep_job.yaml -l step=merge     # the merge Job
#   kubectl wait --for=condition=complete job/flexarm-sweep-merge
#
# Plain Kubernetes has no job-to-job dependency, hence the wait between the two applies (the
# `step` label selects the documents; Argo Workflows or Tekton can chain them instead).
# The image must contain the release `flexarm` binary and the sweep file with its base
# scenario and URDF (here under /work; e.g. a two-stage Dockerfile: `cargo build --release`
# in rust:1, then copy target/release/flexarm, scenarios/ and urdf/ into debian:stable-slim).
# Keep completions, parallelism and SHARDS equal. Results: /out/results.csv on the volume.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: flexarm-sweep-out
spec:
  accessModes: [ReadWriteMany] # every shard pod writes its own shard_<i> directory
  resources:
    requests:
      storage: 5Gi
---
apiVersion: batch/v1
kind: Job
metadata:
  name: flexarm-sweep
  labels: {app: flexarm, step: shards}
spec:
  completionMode: Indexed
  completions: 16 # = SHARDS
  parallelism: 16
  backoffLimitPerIndex: 2 # a failed shard is retried alone (k8s >= 1.29)
  maxFailedIndexes: 0
  template:
    metadata:
      labels: {app: flexarm, step: shards}
    spec:
      restartPolicy: Never
      containers:
        - name: shard
          image: registry.example.org/flexarm:latest
          workingDir: /work
          env:
            - name: SHARDS
              value: "16"
            - name: FILE
              value: scenarios/my_sweep.toml
            - name: THREADS
              value: "4" # = the cpu request
          command: [/bin/sh, -c]
          # JOB_COMPLETION_INDEX is set by Kubernetes for Indexed Jobs (0 … completions-1).
          # A retried index finds its directory and resumes instead of starting over.
          args:
            - |
              set -e
              out=/out/shard_${JOB_COMPLETION_INDEX}
              resume=""
              [ -d "$out" ] && resume=--resume
              exec flexarm sweep "$FILE" --out "$out" \
                --shard "${JOB_COMPLETION_INDEX}/${SHARDS}" --threads "$THREADS" $resume
          resources:
            requests: {cpu: "4", memory: 2Gi}
            limits: {cpu: "4", memory: 2Gi}
          volumeMounts:
            - {name: out, mountPath: /out}
      volumes:
        - name: out
          persistentVolumeClaim: {claimName: flexarm-sweep-out}
---
apiVersion: batch/v1
kind: Job
metadata:
  name: flexarm-sweep-merge
  labels: {app: flexarm, step: merge}
spec:
  backoffLimit: 1
  template:
    metadata:
      labels: {app: flexarm, step: merge}
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: registry.example.org/flexarm:latest
          workingDir: /work
          command: [/bin/sh, -c]
          # Refuses shards of another sweep file; prints "incomplete" if rows are missing.
          args:
            - exec flexarm sweep merge /out/shard_* --out /out
          resources:
            requests: {cpu: "1", memory: 1Gi}
          volumeMounts:
            - {name: out, mountPath: /out}
      volumes:
        - name: out
          persistentVolumeClaim: {claimName: flexarm-sweep-out}
