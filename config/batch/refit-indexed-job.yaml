# Refits journalled scans as a Kubernetes Indexed Job: pod i runs `gonio fit` on line i+1 of
# scans.txt in the volume that holds the state directory (README.md beside this file).
# backoffLimitPerIndex and FailIndex need Kubernetes 1.29 or later (1.28 with its feature gate).
#   kubectl create configmap gonio-refit-scans --from-file=scans.txt
#   kubectl apply -f config/batch/refit-indexed-job.yaml   # set completions to the number of lines
apiVersion: batch/v1
kind: Job
metadata:
  name: gonio-refit
spec:
  completionMode: Indexed
  completions: 3        # the lines of scans.txt
  parallelism: 4        # pods at once (Slurm's %4)
  # A scan that cannot be fitted fails its own index, not the Job (as a Slurm task fails alone):
  # gonio fit's exit 1 is not retried; a pod lost otherwise is, once.
  backoffLimitPerIndex: 1
  maxFailedIndexes: 1000000
  podFailurePolicy:
    rules:
      - action: FailIndex
        onExitCodes: { containerName: refit, operator: In, values: [1] }
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: refit
          image: registry.example.org/gonio:latest   # an image with gonio installed
          env:
            - name: GONIO_FIT_OPTIONS                # the options, in one place
              value: "--atlas 1024"
          command: ["/bin/bash", "-c"]
          args:
            - |
              set -u
              scan=$(sed -n "$((JOB_COMPLETION_INDEX + 1))p" /etc/gonio-refit/scans.txt)
              [ -n "$scan" ] || { echo "no scan on line $((JOB_COMPLETION_INDEX + 1))" >&2; exit 1; }
              gonio fit "$scan" $GONIO_FIT_OPTIONS
              status=$?
              [ "$status" -eq 3 ] && { echo "$scan is current, nothing to do"; exit 0; }
              exit "$status"
          resources:
            requests: { cpu: "2", memory: 8Gi }
          volumeMounts:
            - { name: state, mountPath: /var/lib/gonio }
            - { name: scans, mountPath: /etc/gonio-refit, readOnly: true }
      volumes:
        - name: state
          persistentVolumeClaim: { claimName: gonio-state }
        - name: scans
          configMap: { name: gonio-refit-scans }
