# Step 3: the shards' partials merged into the outputs of one scan.
apiVersion: batch/v1
kind: Job
metadata:
  name: cf-scan-merge
spec:
  backoffLimit: 1
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: registry.example.com/cf-scan:0.1
          command: ["/bin/sh", "-c"]
          args: ["cf-scan merge /data/run/parts/* --out /data/run/scan --force --quiet"]
          resources:
            requests: {cpu: "2", memory: 8Gi}
          volumeMounts:
            - {name: data, mountPath: /data}
      volumes:
        - name: data
          persistentVolumeClaim: {claimName: cf-scan-data}
