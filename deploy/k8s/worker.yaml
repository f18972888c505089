# Workers: stateless; `replicas` is the knob. On termination a worker hands its jobs
# back to the coordinator, which takes seconds: the grace period leaves room for it.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: tells-worker
  labels:
    app.kubernetes.io/name: tells-worker
spec:
  replicas: 4
  selector:
    matchLabels:
      app.kubernetes.io/name: tells-worker
  template:
    metadata:
      labels:
        app.kubernetes.io/name: tells-worker
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
      terminationGracePeriodSeconds: 60
      containers:
        - name: worker
          image: tells
          args: ["tells-worker", "--coordinator", "tells-coordinator:7070", "--slots", "2",
                 "--auth-file", "/run/tells/worker-token", "--spool", "/spool",
                 "--health-file", "/tmp/tells-worker-healthy"]
          env:
            - name: POD_NAME
              valueFrom: {fieldRef: {fieldPath: metadata.name}}
          # Healthy while heartbeats reach the coordinator (the file is touched on each).
          readinessProbe:
            exec:
              command: ["sh", "-c", "test -n \"$(find /tmp/tells-worker-healthy -mmin -1 2>/dev/null)\""]
            periodSeconds: 10
          livenessProbe:
            exec:
              command: ["sh", "-c", "test -n \"$(find /tmp/tells-worker-healthy -mmin -5 2>/dev/null)\""]
            initialDelaySeconds: 60
            periodSeconds: 30
          resources:
            requests: {cpu: "2", memory: 128Mi}
            limits: {memory: 512Mi}
          volumeMounts:
            - name: tokens
              mountPath: /run/tells
              readOnly: true
            - name: spool
              mountPath: /spool
      volumes:
        - name: tokens
          secret:
            secretName: tells-tokens
            items:
              - key: worker-token
                path: worker-token
        - name: spool
          emptyDir: {}
