# The coordinator: one replica (it is the only writer of its SQLite file), its database
# on a PersistentVolumeClaim, a Service for workers and clients.
apiVersion: v1
kind: Service
metadata:
  name: tells-coordinator
  labels:
    app.kubernetes.io/name: tells-coordinator
spec:
  selector:
    app.kubernetes.io/name: tells-coordinator
  ports:
    - name: grpc
      port: 7070
      targetPort: grpc
---
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: tells-coordinator
  labels:
    app.kubernetes.io/name: tells-coordinator
spec:
  serviceName: tells-coordinator
  replicas: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: tells-coordinator
  template:
    metadata:
      labels:
        app.kubernetes.io/name: tells-coordinator
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        fsGroup: 10001
      terminationGracePeriodSeconds: 30
      containers:
        - name: coordinator
          image: tells
          args: ["tells-coordinator", "--listen", "0.0.0.0:7070", "--db", "/data/tells.db",
                 "--auth-file", "/run/tells/auth.txt", "--log-format", "json"]
          ports:
            - name: grpc
              containerPort: 7070
          readinessProbe:
            grpc:
              port: 7070
            periodSeconds: 5
          livenessProbe:
            grpc:
              port: 7070
            initialDelaySeconds: 10
            periodSeconds: 20
            failureThreshold: 3
          resources:
            requests: {cpu: 500m, memory: 256Mi}
            limits: {memory: 1Gi}
          volumeMounts:
            - name: data
              mountPath: /data
            - name: tokens
              mountPath: /run/tells
              readOnly: true
      volumes:
        - name: tokens
          secret:
            secretName: tells-tokens
            items:
              - key: auth.txt
                path: auth.txt
  volumeClaimTemplates:
    - metadata:
        name: data
      spec:
        accessModes: ["ReadWriteOnce"]
        resources:
          requests:
            storage: 5Gi
