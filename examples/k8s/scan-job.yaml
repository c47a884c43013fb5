# Step 2: N shards as an Indexed Job; pod I scores inputs i with i mod N == I.
# Keep `completions` and the N of `--shard auto/N` equal.
apiVersion: batch/v1
kind: Job
metadata:
  name: cf-scan-scan
spec:
  completionMode: Indexed
  completions: 8
  parallelism: 4
  backoffLimitPerIndex: 2
  # A replacement pod starts only once the failed one has gone (no two pods of one index).
  podReplacementPolicy: Failed
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: shard
          image: registry.example.com/cf-scan:0.1
          # {shard} in --out becomes the pod's index; --force lets a retried index replace what
          # an earlier attempt of the same index committed.
          args: ["scan", "/data/logs", "--model", "/data/run/model.json",
                 "--shard", "auto/8", "--out", "/data/run/parts/{shard}",
                 "--per", "population", "--force", "--quiet"]
          env:
            - name: RAYON_NUM_THREADS
              value: "2"
          resources:
            requests: {cpu: "2", memory: 4Gi}
          volumeMounts:
            - {name: data, mountPath: /data}
      volumes:
        - name: data
          persistentVolumeClaim: {claimName: cf-scan-data}
