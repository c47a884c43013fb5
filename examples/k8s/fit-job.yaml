# Step 1: the model, fitted once on training pairs drawn from all inputs.
apiVersion: batch/v1
kind: Job
metadata:
  name: cf-scan-fit
spec:
  backoffLimit: 2
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: fit
          image: registry.example.com/cf-scan:0.1
          args: ["fit", "/data/logs", "--out", "/data/run/model.json", "--sample-inputs", "50", "--train-pairs", "200", "--quiet"]
          resources:
            requests: {cpu: "2", memory: 4Gi}
          volumeMounts:
            - {name: data, mountPath: /data}
      volumes:
        - name: data
          persistentVolumeClaim: {claimName: cf-scan-data}
