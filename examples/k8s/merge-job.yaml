# The merge of examples/k8s/eval-indexed-job.yaml's shards into one run, equal to the same run on
# one machine; apply it once the Indexed Job has no active pods.
apiVersion: batch/v1
kind: Job
metadata:
  name: libero-merge
spec:
  completions: 1
  backoffLimit: 0
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: ghcr.io/YOUR_ORG/libero-integral:latest
          command: ["sh", "-c"]
          args:
            - libero-integral merge /runs/pi05-libero/merged /runs/pi05-libero/shard-*
          volumeMounts:
            - name: runs
              mountPath: /runs
      volumes:
        - name: runs
          persistentVolumeClaim:
            claimName: libero-runs
