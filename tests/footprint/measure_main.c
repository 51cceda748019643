/* The measurement runs on a thread whose whole stack is mapped, so the
 * painting below the stack pointer stays inside it. */
int main(void) {
    pthread_attr_t attr;
    pthread_t thread;
    if (pthread_attr_init(&attr) != 0 || pthread_attr_setstacksize(&attr, 4u << 20) != 0) return 1;
    if (pthread_create(&thread, &attr, measure_all, NULL) != 0) return 1;
    return pthread_join(thread, NULL) != 0;
}
